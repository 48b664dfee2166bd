<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="2.0" modelName="ThrustTubeDevice" guid="{f2c09f31-0455-5afa-b971-bbde0ef9693c}" description="Simulated ThrustTube 2-DoF device engraving plasticine (friction with stiction, force and travel limits, encoder, seeded noise): same ports as the ThrustTubeAdapter" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ThrustTubeDevice" needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">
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
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2" />
    </Unit>
    <Unit name="N.s/m">
      <BaseUnit kg="1" s="-1" />
    </Unit>
    <Unit name="N.s/m2">
      <BaseUnit kg="1" m="-1" s="-1" />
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
    <Unit name="rad">
      <BaseUnit rad="1" />
    </Unit>
    <Unit name="s">
      <BaseUnit s="1" />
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
    <ScalarVariable name="mass[1]" valueReference="0" description="moving mass, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="1.8" />
    </ScalarVariable>
    <ScalarVariable name="mass[2]" valueReference="1" description="moving mass, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="3.0" />
    </ScalarVariable>
    <ScalarVariable name="viscous[1]" valueReference="2" description="viscous friction coefficient b, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s/m" start="8.0" />
    </ScalarVariable>
    <ScalarVariable name="viscous[2]" valueReference="3" description="viscous friction coefficient b, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s/m" start="12.0" />
    </ScalarVariable>
    <ScalarVariable name="coulomb[1]" valueReference="4" description="Coulomb (sliding) friction F_c, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="1.0" />
    </ScalarVariable>
    <ScalarVariable name="coulomb[2]" valueReference="5" description="Coulomb (sliding) friction F_c, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="1.5" />
    </ScalarVariable>
    <ScalarVariable name="stiction[1]" valueReference="6" description="breakaway (stiction) force F_s &gt;= F_c, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="1.1" />
    </ScalarVariable>
    <ScalarVariable name="stiction[2]" valueReference="7" description="breakaway (stiction) force F_s &gt;= F_c, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="1.65" />
    </ScalarVariable>
    <ScalarVariable name="stribeck_velocity[1]" valueReference="8" description="Stribeck velocity v_s, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0.001" />
    </ScalarVariable>
    <ScalarVariable name="stribeck_velocity[2]" valueReference="9" description="Stribeck velocity v_s, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0.001" />
    </ScalarVariable>
    <ScalarVariable name="force_max[1]" valueReference="10" description="drive force limit: the command is clamped to +-force_max, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="40.0" />
    </ScalarVariable>
    <ScalarVariable name="force_max[2]" valueReference="11" description="drive force limit: the command is clamped to +-force_max, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="40.0" />
    </ScalarVariable>
    <ScalarVariable name="travel_min[1]" valueReference="12" description="hard stop (min) with limit switch, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="-0.02" />
    </ScalarVariable>
    <ScalarVariable name="travel_max[1]" valueReference="13" description="hard stop (max) with limit switch, axis 1 (normal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.02" />
    </ScalarVariable>
    <ScalarVariable name="travel_min[2]" valueReference="14" description="hard stop (min) with limit switch, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="-0.1" />
    </ScalarVariable>
    <ScalarVariable name="travel_max[2]" valueReference="15" description="hard stop (max) with limit switch, axis 2 (parallel)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.1" />
    </ScalarVariable>
    <ScalarVariable name="encoder_resolution" valueReference="16" description="encoder quantum of the measured positions" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="1e-06" />
    </ScalarVariable>
    <ScalarVariable name="velocity_noise" valueReference="17" description="standard deviation of the measured velocities' noise" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0.0001" />
    </ScalarVariable>
    <ScalarVariable name="force_noise" valueReference="18" description="standard deviation of the force sensor's noise" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="0.01" />
    </ScalarVariable>
    <ScalarVariable name="substep" valueReference="19" description="integration substep (semi-implicit Euler)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="s" start="0.00025" />
    </ScalarVariable>
    <ScalarVariable name="cross_stiffness" valueReference="20" description="mechanical cross-coupling k12: force -k12 x2 on axis 1, -k12 x1 on axis 2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N/m" start="20.0" />
    </ScalarVariable>
    <ScalarVariable name="cross_damping" valueReference="21" description="mechanical cross-coupling d12: force -d12 v2 on axis 1, -d12 v1 on axis 2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s/m" start="2.0" />
    </ScalarVariable>
    <ScalarVariable name="gravity" valueReference="22" description="gravity along +x1 (into the material); 0 for a horizontal normal axis" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_stiffness" valueReference="23" description="plasticine: elastic contact stiffness k" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N/m" start="5000.0" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_damping" valueReference="24" description="plasticine: contact damping d" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s/m" start="5.0" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_yield_force" valueReference="25" description="plasticine: flow force at the surface F_y0" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="1.0" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_hardening" valueReference="26" description="plasticine: flow-force growth with plastic depth H" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N/m" start="500.0" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_flow_velocity" valueReference="27" description="plasticine: overstress rate v0: flow force F_y (1 + p'/v0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0.002" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_plough_force" valueReference="28" description="plasticine: ploughing drag per depth F_p" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N/m" start="800.0" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_plough_damping" valueReference="29" description="plasticine: velocity-dependent drag per depth b_p" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s/m2" start="300.0" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_plough_velocity" valueReference="30" description="plasticine: tanh smoothing velocity of the drag v_p" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0.001" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_tilt" valueReference="31" description="plasticine: surface tilt against axis 2: depth = x1 + tilt x2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="0.005" />
    </ScalarVariable>
    <ScalarVariable name="plasticine_groove_friction" valueReference="32" description="plasticine: Coulomb friction coefficient of the tool in the groove: f2 += mu f1" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.3" />
    </ScalarVariable>
    <ScalarVariable name="x_start[1]" valueReference="33" description="initial x1 (state [x1, v1, x2, v2])" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="x_start[2]" valueReference="34" description="initial v1 (state [x1, v1, x2, v2])" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="x_start[3]" valueReference="35" description="initial x2 (state [x1, v1, x2, v2])" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="x_start[4]" valueReference="36" description="initial v2 (state [x1, v1, x2, v2])" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="seed" valueReference="37" description="seed of the measurement noise" causality="parameter" variability="fixed" initial="exact">
      <Integer start="0" />
    </ScalarVariable>
    <ScalarVariable name="u1" valueReference="38" description="commanded drive force, axis 1 (normal)" causality="input" variability="continuous">
      <Real unit="N" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="u2" valueReference="39" description="commanded drive force, axis 2 (parallel)" causality="input" variability="continuous">
      <Real unit="N" start="0.0" />
    </ScalarVariable>
    <ScalarVariable name="x1" valueReference="40" description="measured position (encoder), axis 1" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
    <ScalarVariable name="v1" valueReference="41" description="measured velocity, axis 1" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s" />
    </ScalarVariable>
    <ScalarVariable name="x2" valueReference="42" description="measured position (encoder), axis 2" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
    <ScalarVariable name="v2" valueReference="43" description="measured velocity, axis 2" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s" />
    </ScalarVariable>
    <ScalarVariable name="f1" valueReference="44" description="measured contact force (force sensor), axis 1" causality="output" variability="continuous" initial="calculated">
      <Real unit="N" />
    </ScalarVariable>
    <ScalarVariable name="f2" valueReference="45" description="measured contact force (force sensor), axis 2" causality="output" variability="continuous" initial="calculated">
      <Real unit="N" />
    </ScalarVariable>
    <ScalarVariable name="groove" valueReference="46" description="plastic depth p of the groove under the tool" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
    <ScalarVariable name="status" valueReference="47" description="1 limit switch axis 1, 2 limit switch axis 2, 64 force clamped" causality="output" variability="discrete" initial="calculated">
      <Integer />
    </ScalarVariable>
    <ScalarVariable name="delay_steps" valueReference="48" description="sensor + transport delay d [steps, 0..100]: x1 ... f2 at t_k are the measurement of t_(k-d) (the initial one before t = d h)" causality="parameter" variability="fixed" initial="exact">
      <Integer start="0" />
    </ScalarVariable>
    <ScalarVariable name="x1_undelayed" valueReference="49" description="measured position (encoder), axis 1, at t: before the sensor delay" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
    <ScalarVariable name="x2_undelayed" valueReference="50" description="measured position (encoder), axis 2, at t: before the sensor delay" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" />
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="41" dependencies="" />
      <Unknown index="42" dependencies="" />
      <Unknown index="43" dependencies="" />
      <Unknown index="44" dependencies="" />
      <Unknown index="45" dependencies="" />
      <Unknown index="46" dependencies="" />
      <Unknown index="47" dependencies="" />
      <Unknown index="48" dependencies="" />
      <Unknown index="50" dependencies="" />
      <Unknown index="51" dependencies="" />
    </Outputs>
    <InitialUnknowns>
      <Unknown index="41" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="42" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="43" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="44" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="45" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="46" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="47" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="48" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38" />
      <Unknown index="50" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 49" />
      <Unknown index="51" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 49" />
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
