from dsas.v1 import gain_set_pb2 as _gain_set_pb2
from dsas.v1 import problem_pb2 as _problem_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class FaultCode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FAULT_CODE_NONE: _ClassVar[FaultCode]
    FAULT_CODE_NON_FINITE_INPUT: _ClassVar[FaultCode]
    FAULT_CODE_IMPLAUSIBLE_INPUT: _ClassVar[FaultCode]
    FAULT_CODE_MISSING_INPUT: _ClassVar[FaultCode]
    FAULT_CODE_SPEED_OUTSIDE_PREMISE: _ClassVar[FaultCode]
    FAULT_CODE_NON_FINITE_OUTPUT: _ClassVar[FaultCode]
    FAULT_CODE_STALE_SAMPLE: _ClassVar[FaultCode]
    FAULT_CODE_GAIN_SET_MISMATCH: _ClassVar[FaultCode]
    FAULT_CODE_OUTAGE: _ClassVar[FaultCode]
FAULT_CODE_NONE: FaultCode
FAULT_CODE_NON_FINITE_INPUT: FaultCode
FAULT_CODE_IMPLAUSIBLE_INPUT: FaultCode
FAULT_CODE_MISSING_INPUT: FaultCode
FAULT_CODE_SPEED_OUTSIDE_PREMISE: FaultCode
FAULT_CODE_NON_FINITE_OUTPUT: FaultCode
FAULT_CODE_STALE_SAMPLE: FaultCode
FAULT_CODE_GAIN_SET_MISMATCH: FaultCode
FAULT_CODE_OUTAGE: FaultCode

class StepBatchRequest(_message.Message):
    __slots__ = ("gain_set_ids", "samples")
    GAIN_SET_IDS_FIELD_NUMBER: _ClassVar[int]
    SAMPLES_FIELD_NUMBER: _ClassVar[int]
    gain_set_ids: _containers.RepeatedScalarFieldContainer[str]
    samples: _containers.RepeatedCompositeFieldContainer[VehicleSample]
    def __init__(self, gain_set_ids: _Optional[_Iterable[str]] = ..., samples: _Optional[_Iterable[_Union[VehicleSample, _Mapping]]] = ...) -> None: ...

class VehicleSample(_message.Message):
    __slots__ = ("vehicle", "gain_set_index", "step")
    VEHICLE_FIELD_NUMBER: _ClassVar[int]
    GAIN_SET_INDEX_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    vehicle: int
    gain_set_index: int
    step: StepRequest
    def __init__(self, vehicle: _Optional[int] = ..., gain_set_index: _Optional[int] = ..., step: _Optional[_Union[StepRequest, _Mapping]] = ...) -> None: ...

class StepBatchResponse(_message.Message):
    __slots__ = ("results",)
    RESULTS_FIELD_NUMBER: _ClassVar[int]
    results: _containers.RepeatedCompositeFieldContainer[VehicleStepResponse]
    def __init__(self, results: _Optional[_Iterable[_Union[VehicleStepResponse, _Mapping]]] = ...) -> None: ...

class VehicleStepResponse(_message.Message):
    __slots__ = ("vehicle", "step")
    VEHICLE_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    vehicle: int
    step: StepResponse
    def __init__(self, vehicle: _Optional[int] = ..., step: _Optional[_Union[StepResponse, _Mapping]] = ...) -> None: ...

class SynthesizeRequest(_message.Message):
    __slots__ = ("vehicle", "driver", "design")
    VEHICLE_FIELD_NUMBER: _ClassVar[int]
    DRIVER_FIELD_NUMBER: _ClassVar[int]
    DESIGN_FIELD_NUMBER: _ClassVar[int]
    vehicle: _problem_pb2.VehicleParams
    driver: _problem_pb2.DriverParams
    design: _problem_pb2.DesignSpec
    def __init__(self, vehicle: _Optional[_Union[_problem_pb2.VehicleParams, _Mapping]] = ..., driver: _Optional[_Union[_problem_pb2.DriverParams, _Mapping]] = ..., design: _Optional[_Union[_problem_pb2.DesignSpec, _Mapping]] = ...) -> None: ...

class SynthesizeResponse(_message.Message):
    __slots__ = ("gain_set", "cached")
    GAIN_SET_FIELD_NUMBER: _ClassVar[int]
    CACHED_FIELD_NUMBER: _ClassVar[int]
    gain_set: _gain_set_pb2.GainSet
    cached: bool
    def __init__(self, gain_set: _Optional[_Union[_gain_set_pb2.GainSet, _Mapping]] = ..., cached: _Optional[bool] = ...) -> None: ...

class GetGainSetRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class ListGainSetsRequest(_message.Message):
    __slots__ = ("page_size", "page_token")
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    page_size: int
    page_token: str
    def __init__(self, page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class GainSetSummary(_message.Message):
    __slots__ = ("id", "algorithm_version", "gamma", "output_bound", "tau1", "wind_bound_n", "wind_bound_source", "wind_capacity_n", "speed_min_mps", "speed_max_mps", "payload_bytes")
    ID_FIELD_NUMBER: _ClassVar[int]
    ALGORITHM_VERSION_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_BOUND_FIELD_NUMBER: _ClassVar[int]
    TAU1_FIELD_NUMBER: _ClassVar[int]
    WIND_BOUND_N_FIELD_NUMBER: _ClassVar[int]
    WIND_BOUND_SOURCE_FIELD_NUMBER: _ClassVar[int]
    WIND_CAPACITY_N_FIELD_NUMBER: _ClassVar[int]
    SPEED_MIN_MPS_FIELD_NUMBER: _ClassVar[int]
    SPEED_MAX_MPS_FIELD_NUMBER: _ClassVar[int]
    PAYLOAD_BYTES_FIELD_NUMBER: _ClassVar[int]
    id: str
    algorithm_version: str
    gamma: float
    output_bound: float
    tau1: float
    wind_bound_n: float
    wind_bound_source: str
    wind_capacity_n: float
    speed_min_mps: float
    speed_max_mps: float
    payload_bytes: int
    def __init__(self, id: _Optional[str] = ..., algorithm_version: _Optional[str] = ..., gamma: _Optional[float] = ..., output_bound: _Optional[float] = ..., tau1: _Optional[float] = ..., wind_bound_n: _Optional[float] = ..., wind_bound_source: _Optional[str] = ..., wind_capacity_n: _Optional[float] = ..., speed_min_mps: _Optional[float] = ..., speed_max_mps: _Optional[float] = ..., payload_bytes: _Optional[int] = ...) -> None: ...

class StoreFault(_message.Message):
    __slots__ = ("key", "reason")
    KEY_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    key: str
    reason: str
    def __init__(self, key: _Optional[str] = ..., reason: _Optional[str] = ...) -> None: ...

class ListGainSetsResponse(_message.Message):
    __slots__ = ("gain_sets", "faults", "next_page_token")
    GAIN_SETS_FIELD_NUMBER: _ClassVar[int]
    FAULTS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    gain_sets: _containers.RepeatedCompositeFieldContainer[GainSetSummary]
    faults: _containers.RepeatedCompositeFieldContainer[StoreFault]
    next_page_token: str
    def __init__(self, gain_sets: _Optional[_Iterable[_Union[GainSetSummary, _Mapping]]] = ..., faults: _Optional[_Iterable[_Union[StoreFault, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class VehicleState(_message.Message):
    __slots__ = ("v_y", "r", "psi_l", "y_l", "delta", "delta_dot")
    V_Y_FIELD_NUMBER: _ClassVar[int]
    R_FIELD_NUMBER: _ClassVar[int]
    PSI_L_FIELD_NUMBER: _ClassVar[int]
    Y_L_FIELD_NUMBER: _ClassVar[int]
    DELTA_FIELD_NUMBER: _ClassVar[int]
    DELTA_DOT_FIELD_NUMBER: _ClassVar[int]
    v_y: float
    r: float
    psi_l: float
    y_l: float
    delta: float
    delta_dot: float
    def __init__(self, v_y: _Optional[float] = ..., r: _Optional[float] = ..., psi_l: _Optional[float] = ..., y_l: _Optional[float] = ..., delta: _Optional[float] = ..., delta_dot: _Optional[float] = ...) -> None: ...

class StepRequest(_message.Message):
    __slots__ = ("gain_set_id", "seq", "t", "state", "v_x", "driver_torque", "driver_state", "curvature")
    GAIN_SET_ID_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    T_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    V_X_FIELD_NUMBER: _ClassVar[int]
    DRIVER_TORQUE_FIELD_NUMBER: _ClassVar[int]
    DRIVER_STATE_FIELD_NUMBER: _ClassVar[int]
    CURVATURE_FIELD_NUMBER: _ClassVar[int]
    gain_set_id: str
    seq: int
    t: float
    state: VehicleState
    v_x: float
    driver_torque: float
    driver_state: float
    curvature: float
    def __init__(self, gain_set_id: _Optional[str] = ..., seq: _Optional[int] = ..., t: _Optional[float] = ..., state: _Optional[_Union[VehicleState, _Mapping]] = ..., v_x: _Optional[float] = ..., driver_torque: _Optional[float] = ..., driver_state: _Optional[float] = ..., curvature: _Optional[float] = ...) -> None: ...

class StepResponse(_message.Message):
    __slots__ = ("seq", "assist_torque", "u", "u_sat", "saturated", "mu", "theta_d", "memberships", "lyapunov", "in_invariant_set", "fault", "fault_code", "fault_field", "ramping", "feedforward", "beyond_curvature_bound")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    ASSIST_TORQUE_FIELD_NUMBER: _ClassVar[int]
    U_FIELD_NUMBER: _ClassVar[int]
    U_SAT_FIELD_NUMBER: _ClassVar[int]
    SATURATED_FIELD_NUMBER: _ClassVar[int]
    MU_FIELD_NUMBER: _ClassVar[int]
    THETA_D_FIELD_NUMBER: _ClassVar[int]
    MEMBERSHIPS_FIELD_NUMBER: _ClassVar[int]
    LYAPUNOV_FIELD_NUMBER: _ClassVar[int]
    IN_INVARIANT_SET_FIELD_NUMBER: _ClassVar[int]
    FAULT_FIELD_NUMBER: _ClassVar[int]
    FAULT_CODE_FIELD_NUMBER: _ClassVar[int]
    FAULT_FIELD_FIELD_NUMBER: _ClassVar[int]
    RAMPING_FIELD_NUMBER: _ClassVar[int]
    FEEDFORWARD_FIELD_NUMBER: _ClassVar[int]
    BEYOND_CURVATURE_BOUND_FIELD_NUMBER: _ClassVar[int]
    seq: int
    assist_torque: float
    u: float
    u_sat: float
    saturated: bool
    mu: float
    theta_d: float
    memberships: _containers.RepeatedScalarFieldContainer[float]
    lyapunov: float
    in_invariant_set: bool
    fault: str
    fault_code: FaultCode
    fault_field: str
    ramping: bool
    feedforward: float
    beyond_curvature_bound: bool
    def __init__(self, seq: _Optional[int] = ..., assist_torque: _Optional[float] = ..., u: _Optional[float] = ..., u_sat: _Optional[float] = ..., saturated: _Optional[bool] = ..., mu: _Optional[float] = ..., theta_d: _Optional[float] = ..., memberships: _Optional[_Iterable[float]] = ..., lyapunov: _Optional[float] = ..., in_invariant_set: _Optional[bool] = ..., fault: _Optional[str] = ..., fault_code: _Optional[_Union[FaultCode, str]] = ..., fault_field: _Optional[str] = ..., ramping: _Optional[bool] = ..., feedforward: _Optional[float] = ..., beyond_curvature_bound: _Optional[bool] = ...) -> None: ...
