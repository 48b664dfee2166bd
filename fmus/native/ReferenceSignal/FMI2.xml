<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="2.0" modelName="ReferenceSignal" guid="{4af96b5b-5dd7-5f41-a499-7a7ae6d8a452}" description="Desired path r(t) of the engraving task: built-in demonstration (depth 0-2-3-1 mm, 5 cm sweep, 20 s) or a CSV demonstration" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ReferenceSignal" needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="fmi2Functions.c" />
      <File name="cosimulation.c" />
      <File name="zoh.c" />
      <File name="model.c" />
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit m="1" />
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning" description="Log messages with fmi2Warning status." />
    <Category name="logStatusDiscard" description="Log messages with fmi2Discard status." />
    <Category name="logStatusError" description="Log messages with fmi2Error status." />
    <Category name="logStatusFatal" description="Log messages with fmi2Fatal status." />
    <Category name="logAll" description="Log all messages." />
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="20.0" stepSize="0.001" />
  <ModelVariables>
    <ScalarVariable name="csv_file" valueReference="0" description="CSV demonstration (time [s], r1 [m], r2 [m]); empty: built-in EngravingDemonstration" causality="parameter" variability="fixed" initial="exact">
      <String start="" />
    </ScalarVariable>
    <ScalarVariable name="r1" valueReference="1" description="desired position, direction 1 (normal, depth)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
    <ScalarVariable name="r2" valueReference="2" description="desired position, direction 2 (along the surface)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies="" />
      <Unknown index="3" dependencies="" />
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies="1" />
      <Unknown index="3" dependencies="1" />
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
