<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="2.0" modelName="ContactEnvironment" guid="{7dfc96b7-6314-59d7-86c5-ef9de77b6b52}" description="Isotropic linear contact environment f_e = k_e x + d_e x' (Sec. II-A)" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ContactEnvironment" needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="fmi2Functions.c" />
      <File name="cosimulation.c" />
      <File name="zoh.c" />
      <File name="model.c" />
    </SourceFiles>
  </CoSimulation>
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
    <ScalarVariable name="k_e" valueReference="0" description="environment stiffness k_e" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N/m" start="2.0" />
    </ScalarVariable>
    <ScalarVariable name="d_e" valueReference="1" description="environment damping d_e" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s/m" start="1.0" />
    </ScalarVariable>
    <ScalarVariable name="x1" valueReference="2" description="end-effector position, direction 1 (normal)" causality="input" variability="continuous">
      <Real unit="m" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="v1" valueReference="3" description="end-effector velocity, direction 1 (normal)" causality="input" variability="continuous">
      <Real unit="m/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="x2" valueReference="4" description="end-effector position, direction 2 (parallel)" causality="input" variability="continuous">
      <Real unit="m" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="v2" valueReference="5" description="end-effector velocity, direction 2 (parallel)" causality="input" variability="continuous">
      <Real unit="m/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="fe1" valueReference="6" description="contact force on the end effector, direction 1 (normal)" causality="output" variability="continuous" initial="calculated">
      <Real unit="N" />
    </ScalarVariable>
    <ScalarVariable name="fe2" valueReference="7" description="contact force on the end effector, direction 2 (parallel)" causality="output" variability="continuous" initial="calculated">
      <Real unit="N" />
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7" dependencies="3 4" />
      <Unknown index="8" dependencies="5 6" />
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7" dependencies="1 2 3 4" />
      <Unknown index="8" dependencies="1 2 5 6" />
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
