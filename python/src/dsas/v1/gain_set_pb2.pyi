from dsas.v1 import problem_pb2 as _problem_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Matrix(_message.Message):
    __slots__ = ("rows", "cols", "data")
    ROWS_FIELD_NUMBER: _ClassVar[int]
    COLS_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    rows: int
    cols: int
    data: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, rows: _Optional[int] = ..., cols: _Optional[int] = ..., data: _Optional[_Iterable[float]] = ...) -> None: ...

class Vertex(_message.Message):
    __slots__ = ("index", "speed_mps", "inverse_speed_s_per_m", "mu")
    INDEX_FIELD_NUMBER: _ClassVar[int]
    SPEED_MPS_FIELD_NUMBER: _ClassVar[int]
    INVERSE_SPEED_S_PER_M_FIELD_NUMBER: _ClassVar[int]
    MU_FIELD_NUMBER: _ClassVar[int]
    index: int
    speed_mps: float
    inverse_speed_s_per_m: float
    mu: float
    def __init__(self, index: _Optional[int] = ..., speed_mps: _Optional[float] = ..., inverse_speed_s_per_m: _Optional[float] = ..., mu: _Optional[float] = ...) -> None: ...

class TauTrial(_message.Message):
    __slots__ = ("tau_1", "wind_capacity_n", "capacity_status", "gamma", "gamma_status", "verified", "jerk_capacity_mps3", "speed_change_capacity")
    TAU_1_FIELD_NUMBER: _ClassVar[int]
    WIND_CAPACITY_N_FIELD_NUMBER: _ClassVar[int]
    CAPACITY_STATUS_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    GAMMA_STATUS_FIELD_NUMBER: _ClassVar[int]
    VERIFIED_FIELD_NUMBER: _ClassVar[int]
    JERK_CAPACITY_MPS3_FIELD_NUMBER: _ClassVar[int]
    SPEED_CHANGE_CAPACITY_FIELD_NUMBER: _ClassVar[int]
    tau_1: float
    wind_capacity_n: float
    capacity_status: str
    gamma: float
    gamma_status: str
    verified: bool
    jerk_capacity_mps3: float
    speed_change_capacity: float
    def __init__(self, tau_1: _Optional[float] = ..., wind_capacity_n: _Optional[float] = ..., capacity_status: _Optional[str] = ..., gamma: _Optional[float] = ..., gamma_status: _Optional[str] = ..., verified: _Optional[bool] = ..., jerk_capacity_mps3: _Optional[float] = ..., speed_change_capacity: _Optional[float] = ...) -> None: ...

class SolverStats(_message.Message):
    __slots__ = ("solver", "status", "iterations", "solve_seconds", "setup_seconds", "total_seconds", "problems_solved", "trials")
    SOLVER_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    SOLVE_SECONDS_FIELD_NUMBER: _ClassVar[int]
    SETUP_SECONDS_FIELD_NUMBER: _ClassVar[int]
    TOTAL_SECONDS_FIELD_NUMBER: _ClassVar[int]
    PROBLEMS_SOLVED_FIELD_NUMBER: _ClassVar[int]
    TRIALS_FIELD_NUMBER: _ClassVar[int]
    solver: str
    status: str
    iterations: int
    solve_seconds: float
    setup_seconds: float
    total_seconds: float
    problems_solved: int
    trials: _containers.RepeatedCompositeFieldContainer[TauTrial]
    def __init__(self, solver: _Optional[str] = ..., status: _Optional[str] = ..., iterations: _Optional[int] = ..., solve_seconds: _Optional[float] = ..., setup_seconds: _Optional[float] = ..., total_seconds: _Optional[float] = ..., problems_solved: _Optional[int] = ..., trials: _Optional[_Iterable[_Union[TauTrial, _Mapping]]] = ...) -> None: ...

class Verification(_message.Message):
    __slots__ = ("lmi_margin", "x_min_eigenvalue", "input_bound_17", "polyhedron_18", "decay_19", "output_20", "psi_21", "max_h_x_h", "closed_loop_max_real_eigenvalue", "grid_points", "passed", "failures", "gain_consistency_22")
    LMI_MARGIN_FIELD_NUMBER: _ClassVar[int]
    X_MIN_EIGENVALUE_FIELD_NUMBER: _ClassVar[int]
    INPUT_BOUND_17_FIELD_NUMBER: _ClassVar[int]
    POLYHEDRON_18_FIELD_NUMBER: _ClassVar[int]
    DECAY_19_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_20_FIELD_NUMBER: _ClassVar[int]
    PSI_21_FIELD_NUMBER: _ClassVar[int]
    MAX_H_X_H_FIELD_NUMBER: _ClassVar[int]
    CLOSED_LOOP_MAX_REAL_EIGENVALUE_FIELD_NUMBER: _ClassVar[int]
    GRID_POINTS_FIELD_NUMBER: _ClassVar[int]
    PASSED_FIELD_NUMBER: _ClassVar[int]
    FAILURES_FIELD_NUMBER: _ClassVar[int]
    GAIN_CONSISTENCY_22_FIELD_NUMBER: _ClassVar[int]
    lmi_margin: float
    x_min_eigenvalue: float
    input_bound_17: float
    polyhedron_18: float
    decay_19: float
    output_20: float
    psi_21: float
    max_h_x_h: float
    closed_loop_max_real_eigenvalue: float
    grid_points: int
    passed: bool
    failures: _containers.RepeatedScalarFieldContainer[str]
    gain_consistency_22: float
    def __init__(self, lmi_margin: _Optional[float] = ..., x_min_eigenvalue: _Optional[float] = ..., input_bound_17: _Optional[float] = ..., polyhedron_18: _Optional[float] = ..., decay_19: _Optional[float] = ..., output_20: _Optional[float] = ..., psi_21: _Optional[float] = ..., max_h_x_h: _Optional[float] = ..., closed_loop_max_real_eigenvalue: _Optional[float] = ..., grid_points: _Optional[int] = ..., passed: _Optional[bool] = ..., failures: _Optional[_Iterable[str]] = ..., gain_consistency_22: _Optional[float] = ...) -> None: ...

class CertificateData(_message.Message):
    __slots__ = ("x", "s", "v", "w", "x21", "x22", "x23", "x31", "x32", "x33", "tau2", "gamma", "tau2_channels")
    X_FIELD_NUMBER: _ClassVar[int]
    S_FIELD_NUMBER: _ClassVar[int]
    V_FIELD_NUMBER: _ClassVar[int]
    W_FIELD_NUMBER: _ClassVar[int]
    X21_FIELD_NUMBER: _ClassVar[int]
    X22_FIELD_NUMBER: _ClassVar[int]
    X23_FIELD_NUMBER: _ClassVar[int]
    X31_FIELD_NUMBER: _ClassVar[int]
    X32_FIELD_NUMBER: _ClassVar[int]
    X33_FIELD_NUMBER: _ClassVar[int]
    TAU2_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    TAU2_CHANNELS_FIELD_NUMBER: _ClassVar[int]
    x: Matrix
    s: _containers.RepeatedScalarFieldContainer[float]
    v: Matrix
    w: Matrix
    x21: Matrix
    x22: _containers.RepeatedScalarFieldContainer[float]
    x23: _containers.RepeatedScalarFieldContainer[float]
    x31: Matrix
    x32: _containers.RepeatedScalarFieldContainer[float]
    x33: _containers.RepeatedScalarFieldContainer[float]
    tau2: float
    gamma: float
    tau2_channels: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, x: _Optional[_Union[Matrix, _Mapping]] = ..., s: _Optional[_Iterable[float]] = ..., v: _Optional[_Union[Matrix, _Mapping]] = ..., w: _Optional[_Union[Matrix, _Mapping]] = ..., x21: _Optional[_Union[Matrix, _Mapping]] = ..., x22: _Optional[_Iterable[float]] = ..., x23: _Optional[_Iterable[float]] = ..., x31: _Optional[_Union[Matrix, _Mapping]] = ..., x32: _Optional[_Iterable[float]] = ..., x33: _Optional[_Iterable[float]] = ..., tau2: _Optional[float] = ..., gamma: _Optional[float] = ..., tau2_channels: _Optional[_Iterable[float]] = ...) -> None: ...

class PremiseRanges(_message.Message):
    __slots__ = ("speed_min_mps", "speed_max_mps", "inverse_speed_min", "inverse_speed_max", "mu_lo", "mu_hi")
    SPEED_MIN_MPS_FIELD_NUMBER: _ClassVar[int]
    SPEED_MAX_MPS_FIELD_NUMBER: _ClassVar[int]
    INVERSE_SPEED_MIN_FIELD_NUMBER: _ClassVar[int]
    INVERSE_SPEED_MAX_FIELD_NUMBER: _ClassVar[int]
    MU_LO_FIELD_NUMBER: _ClassVar[int]
    MU_HI_FIELD_NUMBER: _ClassVar[int]
    speed_min_mps: float
    speed_max_mps: float
    inverse_speed_min: float
    inverse_speed_max: float
    mu_lo: float
    mu_hi: float
    def __init__(self, speed_min_mps: _Optional[float] = ..., speed_max_mps: _Optional[float] = ..., inverse_speed_min: _Optional[float] = ..., inverse_speed_max: _Optional[float] = ..., mu_lo: _Optional[float] = ..., mu_hi: _Optional[float] = ...) -> None: ...

class GainSet(_message.Message):
    __slots__ = ("id", "algorithm_version", "problem", "premises", "vertices", "performance_output", "constraint_rows", "gains", "lyapunov_p", "gamma", "output_bound", "tau1", "tau2", "wind_bound_n", "wind_bound_source", "wind_capacity_n", "verification", "solver", "certificate", "lateral_accel_max_mps2", "feedforward_budget_nm", "feedback_input_budget_nm", "lateral_jerk_bound_mps3", "lateral_jerk_bound_source", "lateral_jerk_capacity_mps3", "speed_change_bound", "speed_change_capacity")
    ID_FIELD_NUMBER: _ClassVar[int]
    ALGORITHM_VERSION_FIELD_NUMBER: _ClassVar[int]
    PROBLEM_FIELD_NUMBER: _ClassVar[int]
    PREMISES_FIELD_NUMBER: _ClassVar[int]
    VERTICES_FIELD_NUMBER: _ClassVar[int]
    PERFORMANCE_OUTPUT_FIELD_NUMBER: _ClassVar[int]
    CONSTRAINT_ROWS_FIELD_NUMBER: _ClassVar[int]
    GAINS_FIELD_NUMBER: _ClassVar[int]
    LYAPUNOV_P_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_BOUND_FIELD_NUMBER: _ClassVar[int]
    TAU1_FIELD_NUMBER: _ClassVar[int]
    TAU2_FIELD_NUMBER: _ClassVar[int]
    WIND_BOUND_N_FIELD_NUMBER: _ClassVar[int]
    WIND_BOUND_SOURCE_FIELD_NUMBER: _ClassVar[int]
    WIND_CAPACITY_N_FIELD_NUMBER: _ClassVar[int]
    VERIFICATION_FIELD_NUMBER: _ClassVar[int]
    SOLVER_FIELD_NUMBER: _ClassVar[int]
    CERTIFICATE_FIELD_NUMBER: _ClassVar[int]
    LATERAL_ACCEL_MAX_MPS2_FIELD_NUMBER: _ClassVar[int]
    FEEDFORWARD_BUDGET_NM_FIELD_NUMBER: _ClassVar[int]
    FEEDBACK_INPUT_BUDGET_NM_FIELD_NUMBER: _ClassVar[int]
    LATERAL_JERK_BOUND_MPS3_FIELD_NUMBER: _ClassVar[int]
    LATERAL_JERK_BOUND_SOURCE_FIELD_NUMBER: _ClassVar[int]
    LATERAL_JERK_CAPACITY_MPS3_FIELD_NUMBER: _ClassVar[int]
    SPEED_CHANGE_BOUND_FIELD_NUMBER: _ClassVar[int]
    SPEED_CHANGE_CAPACITY_FIELD_NUMBER: _ClassVar[int]
    id: str
    algorithm_version: str
    problem: _problem_pb2.Problem
    premises: PremiseRanges
    vertices: _containers.RepeatedCompositeFieldContainer[Vertex]
    performance_output: Matrix
    constraint_rows: Matrix
    gains: Matrix
    lyapunov_p: Matrix
    gamma: float
    output_bound: float
    tau1: float
    tau2: float
    wind_bound_n: float
    wind_bound_source: str
    wind_capacity_n: float
    verification: Verification
    solver: SolverStats
    certificate: CertificateData
    lateral_accel_max_mps2: float
    feedforward_budget_nm: float
    feedback_input_budget_nm: float
    lateral_jerk_bound_mps3: float
    lateral_jerk_bound_source: str
    lateral_jerk_capacity_mps3: float
    speed_change_bound: float
    speed_change_capacity: float
    def __init__(self, id: _Optional[str] = ..., algorithm_version: _Optional[str] = ..., problem: _Optional[_Union[_problem_pb2.Problem, _Mapping]] = ..., premises: _Optional[_Union[PremiseRanges, _Mapping]] = ..., vertices: _Optional[_Iterable[_Union[Vertex, _Mapping]]] = ..., performance_output: _Optional[_Union[Matrix, _Mapping]] = ..., constraint_rows: _Optional[_Union[Matrix, _Mapping]] = ..., gains: _Optional[_Union[Matrix, _Mapping]] = ..., lyapunov_p: _Optional[_Union[Matrix, _Mapping]] = ..., gamma: _Optional[float] = ..., output_bound: _Optional[float] = ..., tau1: _Optional[float] = ..., tau2: _Optional[float] = ..., wind_bound_n: _Optional[float] = ..., wind_bound_source: _Optional[str] = ..., wind_capacity_n: _Optional[float] = ..., verification: _Optional[_Union[Verification, _Mapping]] = ..., solver: _Optional[_Union[SolverStats, _Mapping]] = ..., certificate: _Optional[_Union[CertificateData, _Mapping]] = ..., lateral_accel_max_mps2: _Optional[float] = ..., feedforward_budget_nm: _Optional[float] = ..., feedback_input_budget_nm: _Optional[float] = ..., lateral_jerk_bound_mps3: _Optional[float] = ..., lateral_jerk_bound_source: _Optional[str] = ..., lateral_jerk_capacity_mps3: _Optional[float] = ..., speed_change_bound: _Optional[float] = ..., speed_change_capacity: _Optional[float] = ...) -> None: ...
