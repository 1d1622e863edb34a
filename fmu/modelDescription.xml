<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="dsas-assist" instantiationToken="{5f0c2a8e-7d1b-4c36-9e3a-d5a5e1c0f014}" description="Shared lateral steering assistance (dsas): each doStep evaluates the T-S PDC law once, through a dsas server's Step stream or in-process" generationTool="dsas-fmu 0.1.0" version="0.1.0" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="dsas_assist" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"/>
  <UnitDefinitions>
    <Unit name="1/m"/>
    <Unit name="N.m"/>
    <Unit name="m"/>
    <Unit name="m/s"/>
    <Unit name="rad"/>
    <Unit name="rad/s"/>
    <Unit name="s"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="Simulation time" unit="s"/>
    <Float64 name="v_y" valueReference="1" causality="input" variability="continuous" description="Lateral speed" unit="m/s" start="0"/>
    <Float64 name="r" valueReference="2" causality="input" variability="continuous" description="Yaw rate" unit="rad/s" start="0"/>
    <Float64 name="psi_l" valueReference="3" causality="input" variability="continuous" description="Heading error at the look-ahead point" unit="rad" start="0"/>
    <Float64 name="y_l" valueReference="4" causality="input" variability="continuous" description="Lateral offset at the look-ahead point" unit="m" start="0"/>
    <Float64 name="delta" valueReference="5" causality="input" variability="continuous" description="Road-wheel angle" unit="rad" start="0"/>
    <Float64 name="delta_dot" valueReference="6" causality="input" variability="continuous" description="Road-wheel angle rate" unit="rad/s" start="0"/>
    <Float64 name="v_x" valueReference="7" causality="input" variability="continuous" description="Longitudinal speed (within the gain set's premise range)" unit="m/s" start="15"/>
    <Float64 name="driver_torque" valueReference="8" causality="input" variability="continuous" description="Measured driver torque T_d" unit="N.m" start="0"/>
    <Float64 name="driver_state" valueReference="9" causality="input" variability="continuous" description="Driver-state monitor output DS in [0, 1]" start="1"/>
    <Float64 name="curvature" valueReference="10" causality="input" variability="continuous" description="Road curvature over the look-ahead window (&gt; 0 left; 0 straight)" unit="1/m" start="0"/>
    <Float64 name="assist_torque" valueReference="20" causality="output" variability="continuous" description="Assistance torque T_c = mu sat(u) (0 on a fault or an outage)" unit="N.m"/>
    <Float64 name="u" valueReference="21" causality="output" variability="continuous" description="Fictive torque u of (15)" unit="N.m"/>
    <Float64 name="u_sat" valueReference="22" causality="output" variability="continuous" description="sat(u)" unit="N.m"/>
    <Float64 name="mu" valueReference="23" causality="output" variability="continuous" description="Authority mu(theta_d) of (9)"/>
    <Float64 name="theta_d" valueReference="24" causality="output" variability="continuous" description="Driver activity theta_d of (11)"/>
    <Int32 name="fault_code" valueReference="25" causality="output" variability="discrete" description="dsas.v1.FaultCode of the last step (0 none, 8 outage: no reply in time)"/>
    <Int32 name="outages" valueReference="26" causality="output" variability="discrete" description="Steps without a reply in time so far"/>
    <String name="server_url" valueReference="40" causality="parameter" variability="fixed" description="dsas server (http://HOST:PORT)"><Start value="http://127.0.0.1:50051"/></String>
    <String name="token" valueReference="41" causality="parameter" variability="fixed" description="Bearer token (empty: none)"><Start value=""/></String>
    <String name="gain_set_id" valueReference="42" causality="parameter" variability="fixed" description="Gain-set id on the server (empty: synthesise problem_json)"><Start value=""/></String>
    <String name="problem_json" valueReference="43" causality="parameter" variability="fixed" description="Problem JSON to synthesise when gain_set_id is empty ({} is the paper's)"><Start value="{}"/></String>
    <Float64 name="step_timeout" valueReference="44" causality="parameter" variability="fixed" description="A Step reply later than this is an outage: zero torque and a warning" unit="s" start="0.05"/>
    <Float64 name="connect_timeout" valueReference="45" causality="parameter" variability="fixed" description="Connecting and opening the Step stream" unit="s" start="2"/>
    <Boolean name="local" valueReference="46" causality="parameter" variability="fixed" description="Evaluate the law in the FMU from gain_set_file instead of the server" start="false"/>
    <String name="gain_set_file" valueReference="47" causality="parameter" variability="fixed" description="Gain-set JSON (dsas synth --json) for the local mode"><Start value=""/></String>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="20"/>
    <Output valueReference="21"/>
    <Output valueReference="22"/>
    <Output valueReference="23"/>
    <Output valueReference="24"/>
    <Output valueReference="25"/>
    <Output valueReference="26"/>
    <InitialUnknown valueReference="20"/>
    <InitialUnknown valueReference="21"/>
    <InitialUnknown valueReference="22"/>
    <InitialUnknown valueReference="23"/>
    <InitialUnknown valueReference="24"/>
    <InitialUnknown valueReference="25"/>
    <InitialUnknown valueReference="26"/>
  </ModelStructure>
</fmiModelDescription>
