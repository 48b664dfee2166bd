<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="3.0" modelName="Plant" instantiationToken="{cfe47d6a-18d3-566d-a9bb-ad5c12b16604}" description="End-effector impedance (1): M_d x'' + K_D x' + K_P x = u - f_e, exact zero-order hold" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="Plant" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
  <UnitDefinitions>
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2" />
    </Unit>
    <Unit name="N.s/m">
      <BaseUnit kg="1" s="-1" />
    </Unit>
    <Unit name="N/m">
      <BaseUnit kg="1" s="-2" />
    </Unit>
    <Unit name="kg">
      <BaseUnit kg="1" />
    </Unit>
    <Unit name="m">
      <BaseUnit m="1" />
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1" />
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2" />
    </Unit>
    <Unit name="s">
      <BaseUnit s="1" />
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning" description="Log messages with fmi3Warning status." />
    <Category name="logStatusDiscard" description="Log messages with fmi3Discard status." />
    <Category name="logStatusError" description="Log messages with fmi3Error status." />
    <Category name="logStatusFatal" description="Log messages with fmi3Fatal status." />
    <Category name="logAll" description="Log all messages." />
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="20.0" stepSize="0.001" />
  <ModelVariables>
    <Float64 name="M_d[1,1]" valueReference="0" description="inertia M_d of eq. (1), row 1, column 1" causality="parameter" variability="fixed" initial="exact" unit="kg" start="1.0" />
    <Float64 name="M_d[1,2]" valueReference="1" description="inertia M_d of eq. (1), row 1, column 2" causality="parameter" variability="fixed" initial="exact" unit="kg" start="0.0" />
    <Float64 name="M_d[2,1]" valueReference="2" description="inertia M_d of eq. (1), row 2, column 1" causality="parameter" variability="fixed" initial="exact" unit="kg" start="0.0" />
    <Float64 name="M_d[2,2]" valueReference="3" description="inertia M_d of eq. (1), row 2, column 2" causality="parameter" variability="fixed" initial="exact" unit="kg" start="1.0" />
    <Float64 name="K_D[1,1]" valueReference="4" description="damping K_D of eq. (1), row 1, column 1" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.0" />
    <Float64 name="K_D[1,2]" valueReference="5" description="damping K_D of eq. (1), row 1, column 2" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.4" />
    <Float64 name="K_D[2,1]" valueReference="6" description="damping K_D of eq. (1), row 2, column 1" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.25" />
    <Float64 name="K_D[2,2]" valueReference="7" description="damping K_D of eq. (1), row 2, column 2" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.5" />
    <Float64 name="K_P[1,1]" valueReference="8" description="stiffness K_P of eq. (1), row 1, column 1" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="1.6" />
    <Float64 name="K_P[1,2]" valueReference="9" description="stiffness K_P of eq. (1), row 1, column 2" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="1.2" />
    <Float64 name="K_P[2,1]" valueReference="10" description="stiffness K_P of eq. (1), row 2, column 1" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="2.25" />
    <Float64 name="K_P[2,2]" valueReference="11" description="stiffness K_P of eq. (1), row 2, column 2" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="1.75" />
    <Float64 name="x_start[1]" valueReference="12" description="initial position x1 (state [x1, v1, x2, v2] at the start time)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.0" />
    <Float64 name="x_start[2]" valueReference="13" description="initial velocity v1 (state [x1, v1, x2, v2] at the start time)" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0.0" />
    <Float64 name="x_start[3]" valueReference="14" description="initial position x2 (state [x1, v1, x2, v2] at the start time)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.0" />
    <Float64 name="x_start[4]" valueReference="15" description="initial velocity v2 (state [x1, v1, x2, v2] at the start time)" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0.0" />
    <Float64 name="u1" valueReference="16" description="control force, direction 1 (normal)" causality="input" variability="continuous" unit="N" start="0.0" />
    <Float64 name="u2" valueReference="17" description="control force, direction 2 (parallel)" causality="input" variability="continuous" unit="N" start="0.0" />
    <Float64 name="fe1" valueReference="18" description="environment contact force, direction 1 (normal)" causality="input" variability="continuous" unit="N" start="0.0" />
    <Float64 name="fe2" valueReference="19" description="environment contact force, direction 2 (parallel)" causality="input" variability="continuous" unit="N" start="0.0" />
    <Float64 name="x1" valueReference="20" description="end-effector position, direction 1" causality="output" variability="continuous" initial="calculated" unit="m" />
    <Float64 name="v1" valueReference="21" description="end-effector velocity, direction 1" causality="output" variability="continuous" initial="calculated" unit="m/s" />
    <Float64 name="x2" valueReference="22" description="end-effector position, direction 2" causality="output" variability="continuous" initial="calculated" unit="m" />
    <Float64 name="v2" valueReference="23" description="end-effector velocity, direction 2" causality="output" variability="continuous" initial="calculated" unit="m/s" />
    <Float64 name="a1" valueReference="24" description="end-effector acceleration, direction 1 (left limit at the communication point, with the force held on the last step)" causality="output" variability="continuous" initial="calculated" unit="m/s2" />
    <Float64 name="a2" valueReference="25" description="end-effector acceleration, direction 2 (left limit at the communication point, with the force held on the last step)" causality="output" variability="continuous" initial="calculated" unit="m/s2" />
    <Float64 name="time" valueReference="26" causality="independent" variability="continuous" unit="s" description="simulation time" />
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="20" dependencies="" />
    <Output valueReference="21" dependencies="" />
    <Output valueReference="22" dependencies="" />
    <Output valueReference="23" dependencies="" />
    <Output valueReference="24" dependencies="" />
    <Output valueReference="25" dependencies="" />
    <InitialUnknown valueReference="20" dependencies="12" />
    <InitialUnknown valueReference="21" dependencies="13" />
    <InitialUnknown valueReference="22" dependencies="14" />
    <InitialUnknown valueReference="23" dependencies="15" />
    <InitialUnknown valueReference="24" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19" />
    <InitialUnknown valueReference="25" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19" />
  </ModelStructure>
</fmiModelDescription>
