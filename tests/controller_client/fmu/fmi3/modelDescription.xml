<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="PD3" instantiationToken="{6f1f0f2e-5b8e-4f6b-9a51-pantocosim-pd3}"
                     description="PD at the frame, FMI 3.0 (test FMU)">
  <CoSimulation modelIdentifier="PD3" canHandleVariableCommunicationStepSize="true"FIXED_STEP/>
  <ModelVariables>
    <Float64 name="time" valueReference="7" causality="independent" variability="continuous"/>
    <Float64 name="kp" valueReference="0" causality="parameter" variability="tunable" start="2000"/>
    <Float64 name="kd" valueReference="1" causality="parameter" variability="tunable" start="100"/>
    <Float64 name="lo" valueReference="2" causality="parameter" variability="tunable" start="-2000"/>
    <Float64 name="hi" valueReference="3" causality="parameter" variability="tunable" start="2000"/>
    <Float64 name="z_head" valueReference="4" causality="input" start="0"/>
    <Float64 name="vz_frame" valueReference="5" causality="input" start="0"/>
    <Float64 name="force" valueReference="6" causality="output"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6"/>
  </ModelStructure>
</fmiModelDescription>
