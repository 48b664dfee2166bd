<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="3.0" modelName="ReferenceSignal" instantiationToken="{2e361277-dcac-5b88-883a-bdc7fad66b00}" description="Desired path r(t) of the engraving task: built-in demonstration (depth 0-2-3-1 mm, 5 cm sweep, 20 s) or a CSV demonstration" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="ReferenceSignal" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit m="1" />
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
    <String name="csv_file" valueReference="0" description="CSV demonstration (time [s], r1 [m], r2 [m]); empty: built-in EngravingDemonstration" causality="parameter" variability="fixed" initial="exact">
      <Start value="" />
    </String>
    <Float64 name="r1" valueReference="1" description="desired position, direction 1 (normal, depth)" causality="output" variability="continuous" initial="calculated" unit="m" />
    <Float64 name="r2" valueReference="2" description="desired position, direction 2 (along the surface)" causality="output" variability="continuous" initial="calculated" unit="m" />
    <Float64 name="time" valueReference="3" causality="independent" variability="continuous" unit="s" description="simulation time" />
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies="" />
    <Output valueReference="2" dependencies="" />
    <InitialUnknown valueReference="1" dependencies="0" />
    <InitialUnknown valueReference="2" dependencies="0" />
  </ModelStructure>
</fmiModelDescription>
