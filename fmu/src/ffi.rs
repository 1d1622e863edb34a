//! The FMI 3.0 C API (`fmi3Functions.h`), written by hand: every function an importer may look up is
//! exported with its C signature; co-simulation forwards to the safe [`crate::model::Instance`], and what
//! the FMU does not offer (model exchange, scheduled execution, FMU state, clocks, derivatives) answers
//! `fmi3Error`.
//!
//! The workspace denies `unsafe_code`. Each item here that needs it carries its own
//! `#[allow(unsafe_code)]` with the reason: the exported functions need `#[no_mangle]` (the importer finds
//! them by their C names), and four helpers turn the importer's raw pointers into Rust references (the
//! instance pointer this FMU handed out, arrays of the lengths the caller passes, C strings, out-parameters).
//! No other code dereferences a pointer. Every exported body runs under `catch_unwind`: a panic becomes
//! `fmi3Fatal`, never an unwind across the C boundary.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::description::INSTANTIATION_TOKEN;
use crate::model::{Instance, StepReport};

const OK: c_int = 0;
const WARNING: c_int = 1;
const ERROR: c_int = 3;
const FATAL: c_int = 4;

/// `fmi3LogMessageCallback`.
type LogFn = extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);

/// What the importer's `fmi3Instance` points to.
struct Fmu {
    model: Instance,
    name: String,
    env: *mut c_void,
    log: Option<LogFn>,
    logging_on: bool,
    time: f64,
    /// `fmi3GetString` results: valid until the next call, as the standard asks.
    strings: Vec<CString>,
}

impl Fmu {
    fn log(&self, status: c_int, category: &str, message: &str) {
        if status == OK && !self.logging_on {
            return;
        }
        if let Some(cb) = self.log {
            let c = CString::new(category).unwrap_or_default();
            let m = CString::new(format!("{}: {message}", self.name).replace('\0', " "))
                .unwrap_or_default();
            cb(self.env, status, c.as_ptr(), m.as_ptr());
        }
    }

    fn error(&self, message: &str) -> c_int {
        self.log(ERROR, "logStatusError", message);
        ERROR
    }
}

/// The instance behind `inst`.
#[allow(unsafe_code)]
fn fmu<'a>(inst: *mut c_void) -> Option<&'a mut Fmu> {
    // SAFETY: a non-null `inst` is a pointer fmi3InstantiateCoSimulation returned (Box::into_raw of an
    // Fmu) and fmi3FreeInstance has not freed; the standard forbids calls on one instance from two
    // threads at once, so the reference is unique for the call.
    (!inst.is_null()).then(|| unsafe { &mut *(inst as *mut Fmu) })
}

/// The caller's array `p` of `n` elements.
#[allow(unsafe_code)]
fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        return Some(&[]);
    }
    // SAFETY: the FMI caller passes an array of at least `n` elements at a non-null `p`.
    (!p.is_null()).then(|| unsafe { std::slice::from_raw_parts(p, n) })
}

/// The caller's output array `p` of `n` elements.
#[allow(unsafe_code)]
fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        return Some(&mut []);
    }
    // SAFETY: the FMI caller passes a writable array of at least `n` elements at a non-null `p`, not
    // aliased by the other arguments.
    (!p.is_null()).then(|| unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// The caller's NUL-terminated UTF-8 string.
#[allow(unsafe_code)]
fn c_str<'a>(p: *const c_char) -> Option<&'a str> {
    // SAFETY: a non-null FMI string argument is NUL-terminated and valid for the call.
    (!p.is_null())
        .then(|| unsafe { CStr::from_ptr(p) })
        .and_then(|s| s.to_str().ok())
}

/// Store `v` in the caller's out-parameter `p` (if it gave one).
#[allow(unsafe_code)]
fn put<T>(p: *mut T, v: T) {
    if !p.is_null() {
        // SAFETY: a non-null FMI out-parameter points to writable storage of its type.
        unsafe { p.write(v) }
    }
}

/// Run `f` on the instance, a panic as `fmi3Fatal`.
fn call(inst: *mut c_void, f: impl FnOnce(&mut Fmu) -> c_int) -> c_int {
    let Some(fmu) = fmu(inst) else {
        return ERROR;
    };
    catch_unwind(AssertUnwindSafe(|| f(fmu))).unwrap_or(FATAL)
}

/// Get or set `values[i]` of `vrs[i]` with `each`, the first failure logged and returned.
fn each(
    inst: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    nvalues: usize,
    mut each: impl FnMut(&mut Fmu, u32, usize) -> Result<(), String>,
) -> c_int {
    call(inst, |fmu| {
        let Some(vrs) = slice(vrs, nvr) else {
            return fmu.error("null valueReferences");
        };
        if nvalues != nvr {
            return fmu.error(&format!(
                "{nvalues} values for {nvr} value references (arrays are not supported)"
            ));
        }
        for (i, &vr) in vrs.iter().enumerate() {
            if let Err(e) = each(fmu, vr, i) {
                return fmu.error(&e);
            }
        }
        OK
    })
}

// ---- common functions -------------------------------------------------------------------------

/// `fmi3GetVersion`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3SetDebugLogging`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3SetDebugLogging(
    instance: *mut c_void,
    logging_on: bool,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> c_int {
    call(instance, |fmu| {
        fmu.logging_on = logging_on;
        OK
    })
}

/// `fmi3InstantiateModelExchange`: not offered (a co-simulation FMU only).
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    _env: *mut c_void,
    _log: Option<LogFn>,
) -> *mut c_void {
    std::ptr::null_mut()
}

/// `fmi3InstantiateCoSimulation`: a new instance with the start values (null for another token).
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[allow(clippy::too_many_arguments)] // the C signature of the standard
#[no_mangle]
pub extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    _event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const u32,
    _n_required_intermediate_variables: usize,
    env: *mut c_void,
    log: Option<LogFn>,
    _intermediate_update: *const c_void,
) -> *mut c_void {
    let made = catch_unwind(AssertUnwindSafe(|| {
        let fmu = Fmu {
            model: Instance::new(),
            name: c_str(instance_name).unwrap_or("dsas-assist").to_string(),
            env,
            log,
            logging_on,
            time: 0.0,
            strings: Vec::new(),
        };
        if c_str(token) != Some(INSTANTIATION_TOKEN) {
            fmu.error(&format!(
                "instantiation token {:?} is not this FMU's {INSTANTIATION_TOKEN}",
                c_str(token).unwrap_or("")
            ));
            return std::ptr::null_mut();
        }
        Box::into_raw(Box::new(fmu)) as *mut c_void
    }));
    made.unwrap_or(std::ptr::null_mut())
}

/// `fmi3InstantiateScheduledExecution`: not offered.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[allow(clippy::too_many_arguments)] // the C signature of the standard
#[no_mangle]
pub extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    _env: *mut c_void,
    _log: Option<LogFn>,
    _clock_update: *const c_void,
    _lock_preemption: *const c_void,
    _unlock_preemption: *const c_void,
) -> *mut c_void {
    std::ptr::null_mut()
}

/// `fmi3FreeInstance`: closes the Step stream and frees the instance.
#[allow(unsafe_code)] // #[no_mangle], and Box::from_raw of the pointer fmi3InstantiateCoSimulation made.
#[allow(clippy::not_unsafe_ptr_arg_deref)] // the C API cannot be `unsafe fn`; the SAFETY note holds
#[no_mangle]
pub extern "C" fn fmi3FreeInstance(instance: *mut c_void) {
    if !instance.is_null() {
        // SAFETY: `instance` came from Box::into_raw in fmi3InstantiateCoSimulation and the standard
        // forbids any call on it after this one.
        let fmu = unsafe { Box::from_raw(instance as *mut Fmu) };
        let _ = catch_unwind(AssertUnwindSafe(move || drop(fmu)));
    }
}

/// `fmi3EnterInitializationMode`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3EnterInitializationMode(
    instance: *mut c_void,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: bool,
    _stop_time: f64,
) -> c_int {
    call(instance, |fmu| {
        fmu.time = start_time;
        OK
    })
}

/// `fmi3ExitInitializationMode`: connects and resolves the gain set (or loads it, in the local mode).
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3ExitInitializationMode(instance: *mut c_void) -> c_int {
    call(instance, |fmu| match fmu.model.initialize() {
        Ok(()) => {
            let how = if fmu.model.params.local {
                format!("local law from {}", fmu.model.params.gain_set_file)
            } else {
                format!("Step stream of {}", fmu.model.params.server_url)
            };
            fmu.log(OK, "logEvents", &format!("initialised: {how}"));
            OK
        }
        Err(e) => fmu.error(&e.to_string()),
    })
}

/// `fmi3EnterEventMode`: no event mode.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3EnterEventMode(instance: *mut c_void) -> c_int {
    call(instance, |fmu| {
        fmu.error("no event mode (hasEventMode = false)")
    })
}

/// `fmi3Terminate`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3Terminate(instance: *mut c_void) -> c_int {
    call(instance, |_| OK)
}

/// `fmi3Reset`: the start values again (closes the Step stream).
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3Reset(instance: *mut c_void) -> c_int {
    call(instance, |fmu| {
        fmu.model = Instance::new();
        fmu.time = 0.0;
        OK
    })
}

// ---- getting and setting variables ------------------------------------------------------------

/// `fmi3GetFloat64`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3GetFloat64(
    instance: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    values: *mut f64,
    nvalues: usize,
) -> c_int {
    let Some(out) = slice_mut(values, nvalues) else {
        return ERROR;
    };
    each(instance, vrs, nvr, nvalues, |fmu, vr, i| {
        out[i] = fmu.model.get_f64(vr, fmu.time).map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// `fmi3SetFloat64`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3SetFloat64(
    instance: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    values: *const f64,
    nvalues: usize,
) -> c_int {
    let Some(vals) = slice(values, nvalues) else {
        return ERROR;
    };
    each(instance, vrs, nvr, nvalues, |fmu, vr, i| {
        fmu.model.set_f64(vr, vals[i]).map_err(|e| e.to_string())
    })
}

/// `fmi3GetInt32`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3GetInt32(
    instance: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    values: *mut i32,
    nvalues: usize,
) -> c_int {
    let Some(out) = slice_mut(values, nvalues) else {
        return ERROR;
    };
    each(instance, vrs, nvr, nvalues, |fmu, vr, i| {
        out[i] = fmu.model.get_i32(vr).map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// `fmi3GetBoolean`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3GetBoolean(
    instance: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    values: *mut bool,
    nvalues: usize,
) -> c_int {
    let Some(out) = slice_mut(values, nvalues) else {
        return ERROR;
    };
    each(instance, vrs, nvr, nvalues, |fmu, vr, i| {
        out[i] = fmu.model.get_bool(vr).map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// `fmi3SetBoolean`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3SetBoolean(
    instance: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    values: *const bool,
    nvalues: usize,
) -> c_int {
    let Some(vals) = slice(values, nvalues) else {
        return ERROR;
    };
    each(instance, vrs, nvr, nvalues, |fmu, vr, i| {
        fmu.model.set_bool(vr, vals[i]).map_err(|e| e.to_string())
    })
}

/// `fmi3GetString`: the pointers stay valid until the next `fmi3GetString` on the instance.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3GetString(
    instance: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    values: *mut *const c_char,
    nvalues: usize,
) -> c_int {
    let Some(out) = slice_mut(values, nvalues) else {
        return ERROR;
    };
    if let Some(f) = fmu(instance) {
        f.strings.clear();
    }
    each(instance, vrs, nvr, nvalues, |fmu, vr, i| {
        let s = fmu.model.get_string(vr).map_err(|e| e.to_string())?;
        let c = CString::new(s).map_err(|_| "a string with a NUL byte".to_string())?;
        out[i] = c.as_ptr();
        fmu.strings.push(c);
        Ok(())
    })
}

/// `fmi3SetString`.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3SetString(
    instance: *mut c_void,
    vrs: *const u32,
    nvr: usize,
    values: *const *const c_char,
    nvalues: usize,
) -> c_int {
    let Some(vals) = slice(values, nvalues) else {
        return ERROR;
    };
    each(instance, vrs, nvr, nvalues, |fmu, vr, i| {
        let s = c_str(vals[i]).ok_or("a null or non-UTF-8 string")?;
        fmu.model.set_string(vr, s).map_err(|e| e.to_string())
    })
}

/// Get and set functions of types this FMU has no variables of: any value reference is an error.
macro_rules! no_variables_of_type {
    ($($name:ident: $ptr:ty;)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: the FMU has no variable of this type.")]
        #[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
        #[no_mangle]
        pub extern "C" fn $name(
            instance: *mut c_void,
            _vrs: *const u32,
            nvr: usize,
            _values: $ptr,
            _nvalues: usize,
        ) -> c_int {
            call(instance, |fmu| {
                if nvr == 0 {
                    OK
                } else {
                    fmu.error(concat!(stringify!($name), ": no variable of this type"))
                }
            })
        }
    )*};
}

no_variables_of_type! {
    fmi3GetFloat32: *mut f32;
    fmi3GetInt8: *mut i8;
    fmi3GetUInt8: *mut u8;
    fmi3GetInt16: *mut i16;
    fmi3GetUInt16: *mut u16;
    fmi3GetUInt32: *mut u32;
    fmi3GetInt64: *mut i64;
    fmi3GetUInt64: *mut u64;
    fmi3SetFloat32: *const f32;
    fmi3SetInt8: *const i8;
    fmi3SetUInt8: *const u8;
    fmi3SetInt16: *const i16;
    fmi3SetUInt16: *const u16;
    fmi3SetInt32: *const i32;
    fmi3SetUInt32: *const u32;
    fmi3SetInt64: *const i64;
    fmi3SetUInt64: *const u64;
}

/// Functions of capabilities the FMU does not declare: `fmi3Error` (logged).
macro_rules! unsupported {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: not offered by this FMU (fmi3Error).")]
        #[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
        #[allow(clippy::too_many_arguments)] // the C signature of the standard
        #[no_mangle]
        pub extern "C" fn $name(instance: *mut c_void, $($arg: $ty),*) -> c_int {
            $(let _ = $arg;)*
            call(instance, |fmu| fmu.error(concat!(stringify!($name), " is not supported")))
        }
    )*};
}

unsupported! {
    fmi3GetBinary(vrs: *const u32, nvr: usize, sizes: *mut usize, values: *mut *const u8, nvalues: usize);
    fmi3SetBinary(vrs: *const u32, nvr: usize, sizes: *const usize, values: *const *const u8, nvalues: usize);
    fmi3GetClock(vrs: *const u32, nvr: usize, values: *mut bool);
    fmi3SetClock(vrs: *const u32, nvr: usize, values: *const bool);
    fmi3GetNumberOfVariableDependencies(vr: u32, n: *mut usize);
    fmi3GetVariableDependencies(dependent: u32, element_indices_of_dependent: *mut usize, independents: *mut u32, element_indices_independents: *mut usize, kinds: *mut c_int, n: usize);
    fmi3GetFMUState(state: *mut *mut c_void);
    fmi3SetFMUState(state: *mut c_void);
    fmi3FreeFMUState(state: *mut *mut c_void);
    fmi3SerializedFMUStateSize(state: *mut c_void, size: *mut usize);
    fmi3SerializeFMUState(state: *mut c_void, bytes: *mut u8, size: usize);
    fmi3DeserializeFMUState(bytes: *const u8, size: usize, state: *mut *mut c_void);
    fmi3GetDirectionalDerivative(unknowns: *const u32, n_unknowns: usize, knowns: *const u32, n_knowns: usize, seed: *const f64, n_seed: usize, sensitivity: *mut f64, n_sensitivity: usize);
    fmi3GetAdjointDerivative(unknowns: *const u32, n_unknowns: usize, knowns: *const u32, n_knowns: usize, seed: *const f64, n_seed: usize, sensitivity: *mut f64, n_sensitivity: usize);
    fmi3EnterConfigurationMode();
    fmi3ExitConfigurationMode();
    fmi3GetIntervalDecimal(vrs: *const u32, nvr: usize, intervals: *mut f64, qualifiers: *mut c_int);
    fmi3GetIntervalFraction(vrs: *const u32, nvr: usize, counters: *mut u64, resolutions: *mut u64, qualifiers: *mut c_int);
    fmi3GetShiftDecimal(vrs: *const u32, nvr: usize, shifts: *mut f64);
    fmi3GetShiftFraction(vrs: *const u32, nvr: usize, counters: *mut u64, resolutions: *mut u64);
    fmi3SetIntervalDecimal(vrs: *const u32, nvr: usize, intervals: *const f64);
    fmi3SetIntervalFraction(vrs: *const u32, nvr: usize, counters: *const u64, resolutions: *const u64);
    fmi3SetShiftDecimal(vrs: *const u32, nvr: usize, shifts: *const f64);
    fmi3SetShiftFraction(vrs: *const u32, nvr: usize, counters: *const u64, resolutions: *const u64);
    fmi3EvaluateDiscreteStates();
    fmi3UpdateDiscreteStates(discrete_states_need_update: *mut bool, terminate: *mut bool, nominals_changed: *mut bool, values_changed: *mut bool, next_event_time_defined: *mut bool, next_event_time: *mut f64);
    fmi3EnterContinuousTimeMode();
    fmi3CompletedIntegratorStep(no_set_state_prior: bool, enter_event_mode: *mut bool, terminate: *mut bool);
    fmi3SetTime(time: f64);
    fmi3SetContinuousStates(x: *const f64, nx: usize);
    fmi3GetContinuousStateDerivatives(derivatives: *mut f64, nx: usize);
    fmi3GetEventIndicators(indicators: *mut f64, n: usize);
    fmi3GetContinuousStates(x: *mut f64, nx: usize);
    fmi3GetNominalsOfContinuousStates(nominals: *mut f64, nx: usize);
    fmi3GetNumberOfEventIndicators(n: *mut usize);
    fmi3GetNumberOfContinuousStates(n: *mut usize);
    fmi3GetOutputDerivatives(vrs: *const u32, nvr: usize, orders: *const i32, values: *mut f64, nvalues: usize);
    fmi3ActivateModelPartition(clock: u32, activation_time: f64);
}

// ---- co-simulation ----------------------------------------------------------------------------

/// `fmi3EnterStepMode`: nothing to do (no event mode).
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[no_mangle]
pub extern "C" fn fmi3EnterStepMode(instance: *mut c_void) -> c_int {
    call(instance, |_| OK)
}

/// `fmi3DoStep`: one law evaluation on the inputs at `current_communication_point` (one Step round trip,
/// or the local law). A reply later than `step_timeout`, or none, gives zero torque, `fault_code` 8 and
/// `fmi3Warning`: the master is never blocked longer than the timeout.
#[allow(unsafe_code)] // #[no_mangle]: the importer looks the C name up.
#[allow(clippy::too_many_arguments)] // the C signature of the standard
#[no_mangle]
pub extern "C" fn fmi3DoStep(
    instance: *mut c_void,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> c_int {
    put(event_handling_needed, false);
    put(terminate_simulation, false);
    put(early_return, false);
    call(instance, |fmu| {
        if !(communication_step_size > 0.0 && communication_step_size.is_finite()) {
            return fmu.error(&format!(
                "communicationStepSize {communication_step_size}: must be finite and > 0"
            ));
        }
        let status = match fmu.model.do_step(current_communication_point) {
            Ok(StepReport::Ok) => OK,
            Ok(StepReport::Outage(why)) => {
                fmu.log(
                    WARNING,
                    "logStatusWarning",
                    &format!(
                        "t = {current_communication_point}: no reply in time, zero torque: {why}"
                    ),
                );
                WARNING
            }
            Err(e) => return fmu.error(&e.to_string()),
        };
        fmu.time = current_communication_point + communication_step_size;
        put(last_successful_time, fmu.time);
        status
    })
}
