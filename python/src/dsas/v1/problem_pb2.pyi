from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class VehicleParams(_message.Message):
    __slots__ = ("mass_kg", "front_axle_distance_m", "rear_axle_distance_m", "wind_arm_m", "look_ahead_m", "tire_contact_length_m", "yaw_inertia_kg_m2", "steering_inertia_kg_m2", "steering_ratio", "steering_damping_nms_per_rad", "front_cornering_stiffness_n_per_rad", "rear_cornering_stiffness_n_per_rad", "drag_coefficient_x", "drag_coefficient_y", "time_to_tangent_s", "preview_time_s")
    MASS_KG_FIELD_NUMBER: _ClassVar[int]
    FRONT_AXLE_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    REAR_AXLE_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    WIND_ARM_M_FIELD_NUMBER: _ClassVar[int]
    LOOK_AHEAD_M_FIELD_NUMBER: _ClassVar[int]
    TIRE_CONTACT_LENGTH_M_FIELD_NUMBER: _ClassVar[int]
    YAW_INERTIA_KG_M2_FIELD_NUMBER: _ClassVar[int]
    STEERING_INERTIA_KG_M2_FIELD_NUMBER: _ClassVar[int]
    STEERING_RATIO_FIELD_NUMBER: _ClassVar[int]
    STEERING_DAMPING_NMS_PER_RAD_FIELD_NUMBER: _ClassVar[int]
    FRONT_CORNERING_STIFFNESS_N_PER_RAD_FIELD_NUMBER: _ClassVar[int]
    REAR_CORNERING_STIFFNESS_N_PER_RAD_FIELD_NUMBER: _ClassVar[int]
    DRAG_COEFFICIENT_X_FIELD_NUMBER: _ClassVar[int]
    DRAG_COEFFICIENT_Y_FIELD_NUMBER: _ClassVar[int]
    TIME_TO_TANGENT_S_FIELD_NUMBER: _ClassVar[int]
    PREVIEW_TIME_S_FIELD_NUMBER: _ClassVar[int]
    mass_kg: float
    front_axle_distance_m: float
    rear_axle_distance_m: float
    wind_arm_m: float
    look_ahead_m: float
    tire_contact_length_m: float
    yaw_inertia_kg_m2: float
    steering_inertia_kg_m2: float
    steering_ratio: float
    steering_damping_nms_per_rad: float
    front_cornering_stiffness_n_per_rad: float
    rear_cornering_stiffness_n_per_rad: float
    drag_coefficient_x: float
    drag_coefficient_y: float
    time_to_tangent_s: float
    preview_time_s: float
    def __init__(self, mass_kg: _Optional[float] = ..., front_axle_distance_m: _Optional[float] = ..., rear_axle_distance_m: _Optional[float] = ..., wind_arm_m: _Optional[float] = ..., look_ahead_m: _Optional[float] = ..., tire_contact_length_m: _Optional[float] = ..., yaw_inertia_kg_m2: _Optional[float] = ..., steering_inertia_kg_m2: _Optional[float] = ..., steering_ratio: _Optional[float] = ..., steering_damping_nms_per_rad: _Optional[float] = ..., front_cornering_stiffness_n_per_rad: _Optional[float] = ..., rear_cornering_stiffness_n_per_rad: _Optional[float] = ..., drag_coefficient_x: _Optional[float] = ..., drag_coefficient_y: _Optional[float] = ..., time_to_tangent_s: _Optional[float] = ..., preview_time_s: _Optional[float] = ...) -> None: ...

class DriverParams(_message.Message):
    __slots__ = ("k_d1_nm_per_rad", "k_d2_nm_per_rad", "max_torque_nm", "sigma_1", "sigma_2", "sigma_3")
    K_D1_NM_PER_RAD_FIELD_NUMBER: _ClassVar[int]
    K_D2_NM_PER_RAD_FIELD_NUMBER: _ClassVar[int]
    MAX_TORQUE_NM_FIELD_NUMBER: _ClassVar[int]
    SIGMA_1_FIELD_NUMBER: _ClassVar[int]
    SIGMA_2_FIELD_NUMBER: _ClassVar[int]
    SIGMA_3_FIELD_NUMBER: _ClassVar[int]
    k_d1_nm_per_rad: float
    k_d2_nm_per_rad: float
    max_torque_nm: float
    sigma_1: float
    sigma_2: float
    sigma_3: float
    def __init__(self, k_d1_nm_per_rad: _Optional[float] = ..., k_d2_nm_per_rad: _Optional[float] = ..., max_torque_nm: _Optional[float] = ..., sigma_1: _Optional[float] = ..., sigma_2: _Optional[float] = ..., sigma_3: _Optional[float] = ...) -> None: ...

class WeightingParams(_message.Message):
    __slots__ = ("omega_1", "omega_2", "omega_3", "mu_min")
    OMEGA_1_FIELD_NUMBER: _ClassVar[int]
    OMEGA_2_FIELD_NUMBER: _ClassVar[int]
    OMEGA_3_FIELD_NUMBER: _ClassVar[int]
    MU_MIN_FIELD_NUMBER: _ClassVar[int]
    omega_1: float
    omega_2: float
    omega_3: float
    mu_min: float
    def __init__(self, omega_1: _Optional[float] = ..., omega_2: _Optional[float] = ..., omega_3: _Optional[float] = ..., mu_min: _Optional[float] = ...) -> None: ...

class StateConstraints(_message.Message):
    __slots__ = ("y_front_m", "yaw_rate_rad_s", "heading_error_rad", "steering_rate_rad_s")
    Y_FRONT_M_FIELD_NUMBER: _ClassVar[int]
    YAW_RATE_RAD_S_FIELD_NUMBER: _ClassVar[int]
    HEADING_ERROR_RAD_FIELD_NUMBER: _ClassVar[int]
    STEERING_RATE_RAD_S_FIELD_NUMBER: _ClassVar[int]
    y_front_m: float
    yaw_rate_rad_s: float
    heading_error_rad: float
    steering_rate_rad_s: float
    def __init__(self, y_front_m: _Optional[float] = ..., yaw_rate_rad_s: _Optional[float] = ..., heading_error_rad: _Optional[float] = ..., steering_rate_rad_s: _Optional[float] = ...) -> None: ...

class DesignSpec(_message.Message):
    __slots__ = ("speed_min_mps", "speed_max_mps", "mu_lo", "mu_hi", "u_max_nm", "wind_bound_n", "disturbance_level", "constraints", "tau_1_candidates", "lmi_margin", "state_scaling", "weighting", "lateral_accel_max_mps2", "lateral_jerk_bound_mps3", "longitudinal_accel_max_mps2")
    SPEED_MIN_MPS_FIELD_NUMBER: _ClassVar[int]
    SPEED_MAX_MPS_FIELD_NUMBER: _ClassVar[int]
    MU_LO_FIELD_NUMBER: _ClassVar[int]
    MU_HI_FIELD_NUMBER: _ClassVar[int]
    U_MAX_NM_FIELD_NUMBER: _ClassVar[int]
    WIND_BOUND_N_FIELD_NUMBER: _ClassVar[int]
    DISTURBANCE_LEVEL_FIELD_NUMBER: _ClassVar[int]
    CONSTRAINTS_FIELD_NUMBER: _ClassVar[int]
    TAU_1_CANDIDATES_FIELD_NUMBER: _ClassVar[int]
    LMI_MARGIN_FIELD_NUMBER: _ClassVar[int]
    STATE_SCALING_FIELD_NUMBER: _ClassVar[int]
    WEIGHTING_FIELD_NUMBER: _ClassVar[int]
    LATERAL_ACCEL_MAX_MPS2_FIELD_NUMBER: _ClassVar[int]
    LATERAL_JERK_BOUND_MPS3_FIELD_NUMBER: _ClassVar[int]
    LONGITUDINAL_ACCEL_MAX_MPS2_FIELD_NUMBER: _ClassVar[int]
    speed_min_mps: float
    speed_max_mps: float
    mu_lo: float
    mu_hi: float
    u_max_nm: float
    wind_bound_n: float
    disturbance_level: float
    constraints: StateConstraints
    tau_1_candidates: _containers.RepeatedScalarFieldContainer[float]
    lmi_margin: float
    state_scaling: _containers.RepeatedScalarFieldContainer[float]
    weighting: WeightingParams
    lateral_accel_max_mps2: float
    lateral_jerk_bound_mps3: float
    longitudinal_accel_max_mps2: float
    def __init__(self, speed_min_mps: _Optional[float] = ..., speed_max_mps: _Optional[float] = ..., mu_lo: _Optional[float] = ..., mu_hi: _Optional[float] = ..., u_max_nm: _Optional[float] = ..., wind_bound_n: _Optional[float] = ..., disturbance_level: _Optional[float] = ..., constraints: _Optional[_Union[StateConstraints, _Mapping]] = ..., tau_1_candidates: _Optional[_Iterable[float]] = ..., lmi_margin: _Optional[float] = ..., state_scaling: _Optional[_Iterable[float]] = ..., weighting: _Optional[_Union[WeightingParams, _Mapping]] = ..., lateral_accel_max_mps2: _Optional[float] = ..., lateral_jerk_bound_mps3: _Optional[float] = ..., longitudinal_accel_max_mps2: _Optional[float] = ...) -> None: ...

class Problem(_message.Message):
    __slots__ = ("vehicle", "driver", "design")
    VEHICLE_FIELD_NUMBER: _ClassVar[int]
    DRIVER_FIELD_NUMBER: _ClassVar[int]
    DESIGN_FIELD_NUMBER: _ClassVar[int]
    vehicle: VehicleParams
    driver: DriverParams
    design: DesignSpec
    def __init__(self, vehicle: _Optional[_Union[VehicleParams, _Mapping]] = ..., driver: _Optional[_Union[DriverParams, _Mapping]] = ..., design: _Optional[_Union[DesignSpec, _Mapping]] = ...) -> None: ...
