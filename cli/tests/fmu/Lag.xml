<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Lag" instantiationToken="{5b3c8f2e-lag}" description="A first-order lag ECU, model exchange only">
  <ModelExchange modelIdentifier="Lag"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="speed_mps" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float64 name="tau_s" valueReference="2" causality="parameter" variability="fixed" start="0.02"/>
    <Float64 name="current_fl_a" valueReference="3" causality="output" variability="continuous" initial="exact" start="0.3"/>
    <Float64 name="current_fr_a" valueReference="4" causality="output" variability="continuous" initial="exact" start="0.3"/>
    <Float64 name="current_rl_a" valueReference="5" causality="output" variability="continuous" initial="exact" start="0.3"/>
    <Float64 name="current_rr_a" valueReference="6" causality="output" variability="continuous" initial="exact" start="0.3"/>
    <Float64 name="der(current_fl_a)" valueReference="7" causality="local" variability="continuous" derivative="3"/>
    <Float64 name="der(current_fr_a)" valueReference="8" causality="local" variability="continuous" derivative="4"/>
    <Float64 name="der(current_rl_a)" valueReference="9" causality="local" variability="continuous" derivative="5"/>
    <Float64 name="der(current_rr_a)" valueReference="10" causality="local" variability="continuous" derivative="6"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3"/>
    <Output valueReference="4"/>
    <Output valueReference="5"/>
    <Output valueReference="6"/>
    <ContinuousStateDerivative valueReference="7"/>
    <ContinuousStateDerivative valueReference="8"/>
    <ContinuousStateDerivative valueReference="9"/>
    <ContinuousStateDerivative valueReference="10"/>
  </ModelStructure>
</fmiModelDescription>
