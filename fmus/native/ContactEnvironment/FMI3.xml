<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="3.0" modelName="ContactEnvironment" instantiationToken="{86223182-cd6e-50a9-918e-bc0059dd2253}" description="Isotropic linear contact environment f_e = k_e x + d_e x' (Sec. II-A)" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="ContactEnvironment" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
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
    <Float64 name="k_e" valueReference="0" description="environment stiffness k_e" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="2.0" />
    <Float64 name="d_e" valueReference="1" description="environment damping d_e" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.0" />
    <Float64 name="x1" valueReference="2" description="end-effector position, direction 1 (normal)" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v1" valueReference="3" description="end-effector velocity, direction 1 (normal)" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="x2" valueReference="4" description="end-effector position, direction 2 (parallel)" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v2" valueReference="5" description="end-effector velocity, direction 2 (parallel)" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="fe1" valueReference="6" description="contact force on the end effector, direction 1 (normal)" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Float64 name="fe2" valueReference="7" description="contact force on the end effector, direction 2 (parallel)" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Float64 name="time" valueReference="8" causality="independent" variability="continuous" unit="s" description="simulation time" />
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6" dependencies="2 3" />
    <Output valueReference="7" dependencies="4 5" />
    <InitialUnknown valueReference="6" dependencies="0 1 2 3" />
    <InitialUnknown valueReference="7" dependencies="0 1 4 5" />
  </ModelStructure>
</fmiModelDescription>
