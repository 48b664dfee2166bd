<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="2.0" modelName="ReferenceModel" guid="{fb3baf99-2915-5367-ad97-27c2dee0dd02}" description="Reference model (5) x*' = A* x* + B* M r with prefilter M (exact zero-order hold)" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ReferenceModel" needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="fmi2Functions.c" />
      <File name="cosimulation.c" />
      <File name="zoh.c" />
      <File name="model.c" />
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="1">
      <BaseUnit />
    </Unit>
    <Unit name="1/s">
      <BaseUnit s="-1" />
    </Unit>
    <Unit name="1/s2">
      <BaseUnit s="-2" />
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
    <ScalarVariable name="A_star[1,1]" valueReference="0" description="A* of eq. (5), row 1, column 1 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[1,2]" valueReference="1" description="A* of eq. (5), row 1, column 2 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="1.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[1,3]" valueReference="2" description="A* of eq. (5), row 1, column 3 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[1,4]" valueReference="3" description="A* of eq. (5), row 1, column 4 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[2,1]" valueReference="4" description="A* of eq. (5), row 2, column 1 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="-15.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[2,2]" valueReference="5" description="A* of eq. (5), row 2, column 2 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="-11.25" />
    </ScalarVariable>
    <ScalarVariable name="A_star[2,3]" valueReference="6" description="A* of eq. (5), row 2, column 3 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="-1.2" />
    </ScalarVariable>
    <ScalarVariable name="A_star[2,4]" valueReference="7" description="A* of eq. (5), row 2, column 4 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="-1.6" />
    </ScalarVariable>
    <ScalarVariable name="A_star[3,1]" valueReference="8" description="A* of eq. (5), row 3, column 1 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[3,2]" valueReference="9" description="A* of eq. (5), row 3, column 2 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[3,3]" valueReference="10" description="A* of eq. (5), row 3, column 3 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[3,4]" valueReference="11" description="A* of eq. (5), row 3, column 4 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="1.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[4,1]" valueReference="12" description="A* of eq. (5), row 4, column 1 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="-2.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[4,2]" valueReference="13" description="A* of eq. (5), row 4, column 2 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="-3.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[4,3]" valueReference="14" description="A* of eq. (5), row 4, column 3 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="-2.0" />
    </ScalarVariable>
    <ScalarVariable name="A_star[4,4]" valueReference="15" description="A* of eq. (5), row 4, column 4 (Sec. IV-A)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="-3.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[1,1]" valueReference="16" description="B* of eq. (5), row 1, column 1 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[1,2]" valueReference="17" description="B* of eq. (5), row 1, column 2 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[2,1]" valueReference="18" description="B* of eq. (5), row 2, column 1 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="1.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[2,2]" valueReference="19" description="B* of eq. (5), row 2, column 2 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[3,1]" valueReference="20" description="B* of eq. (5), row 3, column 1 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[3,2]" valueReference="21" description="B* of eq. (5), row 3, column 2 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[4,1]" valueReference="22" description="B* of eq. (5), row 4, column 1 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="B_star[4,2]" valueReference="23" description="B* of eq. (5), row 4, column 2 (Sec. IV-A: B* = B)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="1.0" />
    </ScalarVariable>
    <ScalarVariable name="prefilter" valueReference="24" description="apply r := M r with M = (-C A*^-1 B*)^-1 so x* settles on r (the paper's A* has static gain != I); false: eq. (5) verbatim" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true" />
    </ScalarVariable>
    <ScalarVariable name="r1" valueReference="25" description="desired position r_d, direction 1 (normal)" causality="input" variability="continuous">
      <Real unit="m" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="r2" valueReference="26" description="desired position r_d, direction 2 (parallel)" causality="input" variability="continuous">
      <Real unit="m" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="x1_ref" valueReference="27" description="reference position x*_1" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
    <ScalarVariable name="v1_ref" valueReference="28" description="reference velocity dx*_1/dt" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s" />
    </ScalarVariable>
    <ScalarVariable name="a1_ref" valueReference="29" description="reference acceleration d2x*_1/dt2 (left limit at the communication point, with the r held on the last step)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s2" />
    </ScalarVariable>
    <ScalarVariable name="x2_ref" valueReference="30" description="reference position x*_2" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
    <ScalarVariable name="v2_ref" valueReference="31" description="reference velocity dx*_2/dt" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s" />
    </ScalarVariable>
    <ScalarVariable name="a2_ref" valueReference="32" description="reference acceleration d2x*_2/dt2 (left limit at the communication point, with the r held on the last step)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s2" />
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="28" dependencies="" />
      <Unknown index="29" dependencies="" />
      <Unknown index="30" dependencies="" />
      <Unknown index="31" dependencies="" />
      <Unknown index="32" dependencies="" />
      <Unknown index="33" dependencies="" />
    </Outputs>
    <InitialUnknowns>
      <Unknown index="28" dependencies="" />
      <Unknown index="29" dependencies="" />
      <Unknown index="30" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27" />
      <Unknown index="31" dependencies="" />
      <Unknown index="32" dependencies="" />
      <Unknown index="33" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27" />
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
