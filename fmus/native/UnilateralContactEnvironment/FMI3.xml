<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="3.0" modelName="UnilateralContactEnvironment" instantiationToken="{7ca00f69-fcbe-5460-b4dd-0073c7a02ccc}" description="Unilateral nonlinear contact: f_e1 = k_e x1 (1 + x1/depth_scale) + d_e x1' for x1 &gt; 0, else 0" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="UnilateralContactEnvironment" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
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
    <Unit name="m">
      <BaseUnit m="1" />
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1" />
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
    <Float64 name="k_e" valueReference="0" description="stiffness at the surface k_e" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="4.0" />
    <Float64 name="d_e" valueReference="1" description="damping d_e" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.0" />
    <Float64 name="depth_scale" valueReference="2" description="depth at which the normal stiffness has doubled (compaction)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.002" />
    <Float64 name="x1" valueReference="3" description="end-effector position, direction 1 (normal, &gt; 0 below the surface)" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v1" valueReference="4" description="end-effector velocity, direction 1 (normal, &gt; 0 below the surface)" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="x2" valueReference="5" description="end-effector position, direction 2 (parallel)" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v2" valueReference="6" description="end-effector velocity, direction 2 (parallel)" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="fe1" valueReference="7" description="contact force on the end effector, direction 1 (normal)" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Float64 name="fe2" valueReference="8" description="contact force on the end effector, direction 2 (parallel; 0 out of contact)" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Float64 name="time" valueReference="9" causality="independent" variability="continuous" unit="s" description="simulation time" />
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="7" dependencies="3 4" />
    <Output valueReference="8" dependencies="3 5 6" />
    <InitialUnknown valueReference="7" dependencies="0 1 2 3 4" />
    <InitialUnknown valueReference="8" dependencies="0 1 2 3 5 6" />
  </ModelStructure>
</fmiModelDescription>
