<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="3.0" modelName="ThrustTubeAdapter" instantiationToken="{da87ac4e-2b3b-5cfd-b27e-4db09f3955cb}" description="Hardware-in-the-loop adapter to the ThrustTube 2-DoF haptic device (UDP protocol v2, authenticated; v1 on request): same ports as Plant + ContactEnvironment" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="ThrustTubeAdapter" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
  <UnitDefinitions>
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2" />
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
    <String name="address" valueReference="0" description="device IPv4 address (default loopback: the emulator)" causality="parameter" variability="fixed" initial="exact">
      <Start value="127.0.0.1" />
    </String>
    <Int32 name="port" valueReference="1" description="device UDP port" causality="parameter" variability="fixed" initial="exact" start="50210" />
    <Int32 name="local_port" valueReference="2" description="UDP port of this end (0: any free port)" causality="parameter" variability="fixed" initial="exact" start="0" />
    <Int32 name="protocol_version" valueReference="3" description="2: authenticated (HMAC-SHA-256, key_file); 1: the unauthenticated version 1, only for device programs that speak nothing else" causality="parameter" variability="fixed" initial="exact" start="2" />
    <String name="key_file" valueReference="4" description="pre-shared key file of version 2, the device program's too (empty: $ESCMRAC_HIL_KEY_FILE)" causality="parameter" variability="fixed" initial="exact">
      <Start value="" />
    </String>
    <Float64 name="receive_timeout" valueReference="5" description="longest wait for the state answering a command; then: lost link" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.02" />
    <Float64 name="retry_interval" valueReference="6" description="re-send the command (new sequence number) after this long without an answer (0: never)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.002" />
    <Float64 name="connect_timeout" valueReference="7" description="longest wait for the device's answer to the first (HELLO) command" causality="parameter" variability="fixed" initial="exact" unit="s" start="1.0" />
    <Float64 name="force_limit[1]" valueReference="8" description="commanded force is clamped to +-force_limit, direction 1 (normal)" causality="parameter" variability="fixed" initial="exact" unit="N" start="10.0" />
    <Float64 name="position_min[1]" valueReference="9" description="lowest safe measured position, direction 1 (normal): below it the run stops" causality="parameter" variability="fixed" initial="exact" unit="m" start="-0.01" />
    <Float64 name="position_max[1]" valueReference="10" description="highest safe measured position, direction 1 (normal): above it the run stops" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.01" />
    <Float64 name="force_limit[2]" valueReference="11" description="commanded force is clamped to +-force_limit, direction 2 (parallel)" causality="parameter" variability="fixed" initial="exact" unit="N" start="10.0" />
    <Float64 name="position_min[2]" valueReference="12" description="lowest safe measured position, direction 2 (parallel): below it the run stops" causality="parameter" variability="fixed" initial="exact" unit="m" start="-0.02" />
    <Float64 name="position_max[2]" valueReference="13" description="highest safe measured position, direction 2 (parallel): above it the run stops" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.08" />
    <Float64 name="u1" valueReference="14" description="commanded force, direction 1 (normal)" causality="input" variability="continuous" unit="N" start="0.0" />
    <Float64 name="u2" valueReference="15" description="commanded force, direction 2 (parallel)" causality="input" variability="continuous" unit="N" start="0.0" />
    <Float64 name="x1" valueReference="16" description="measured position, direction 1, at the device's receipt of the step's command" causality="output" variability="continuous" initial="calculated" unit="m" />
    <Float64 name="v1" valueReference="17" description="measured velocity, direction 1, at the device's receipt of the step's command" causality="output" variability="continuous" initial="calculated" unit="m/s" />
    <Float64 name="x2" valueReference="18" description="measured position, direction 2, at the device's receipt of the step's command" causality="output" variability="continuous" initial="calculated" unit="m" />
    <Float64 name="v2" valueReference="19" description="measured velocity, direction 2, at the device's receipt of the step's command" causality="output" variability="continuous" initial="calculated" unit="m/s" />
    <Float64 name="f1" valueReference="20" description="measured contact force (force sensor), direction 1, at the device's receipt of the step's command" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Float64 name="f2" valueReference="21" description="measured contact force (force sensor), direction 2, at the device's receipt of the step's command" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Int32 name="status" valueReference="22" description="device bits 1 limit 1, 2 limit 2, 4 fault, 8 e-stop, 16 watchdog tripped, 32 force enabled, 64 device clamped | adapter bits 256 link lost, 512 force clamped, 1024 position limit, 2048 device fault/e-stop, 4096 bad input (non-finite u, bad parameters)" causality="output" variability="discrete" initial="calculated" />
    <Int32 name="rejected" valueReference="23" description="state datagrams rejected so far (all reasons)" causality="output" variability="discrete" initial="calculated" />
    <Int32 name="rejected_malformed" valueReference="24" description="rejected: truncated, bad magic, length, checksum or tag (MAC), type or non-finite" causality="output" variability="discrete" initial="calculated" />
    <Int32 name="rejected_version" valueReference="25" description="rejected: wrong protocol version" causality="output" variability="discrete" initial="calculated" />
    <Int32 name="rejected_sequence" valueReference="26" description="rejected: foreign session, duplicate, out-of-order or stale sequence number" causality="output" variability="discrete" initial="calculated" />
    <Int32 name="retries" valueReference="27" description="commands re-sent for want of an answer" causality="output" variability="discrete" initial="calculated" />
    <Int32 name="device_rejected" valueReference="28" description="datagrams the device has rejected so far" causality="output" variability="discrete" initial="calculated" />
    <Float64 name="rtt" valueReference="29" description="round-trip time of the step's exchange" causality="output" variability="continuous" initial="calculated" unit="s" />
    <Float64 name="time" valueReference="30" causality="independent" variability="continuous" unit="s" description="simulation time" />
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="16" dependencies="" />
    <Output valueReference="17" dependencies="" />
    <Output valueReference="18" dependencies="" />
    <Output valueReference="19" dependencies="" />
    <Output valueReference="20" dependencies="" />
    <Output valueReference="21" dependencies="" />
    <Output valueReference="22" dependencies="" />
    <Output valueReference="23" dependencies="" />
    <Output valueReference="24" dependencies="" />
    <Output valueReference="25" dependencies="" />
    <Output valueReference="26" dependencies="" />
    <Output valueReference="27" dependencies="" />
    <Output valueReference="28" dependencies="" />
    <Output valueReference="29" dependencies="" />
    <InitialUnknown valueReference="16" dependencies="" />
    <InitialUnknown valueReference="17" dependencies="" />
    <InitialUnknown valueReference="18" dependencies="" />
    <InitialUnknown valueReference="19" dependencies="" />
    <InitialUnknown valueReference="20" dependencies="" />
    <InitialUnknown valueReference="21" dependencies="" />
    <InitialUnknown valueReference="22" dependencies="" />
    <InitialUnknown valueReference="23" dependencies="" />
    <InitialUnknown valueReference="24" dependencies="" />
    <InitialUnknown valueReference="25" dependencies="" />
    <InitialUnknown valueReference="26" dependencies="" />
    <InitialUnknown valueReference="27" dependencies="" />
    <InitialUnknown valueReference="28" dependencies="" />
    <InitialUnknown valueReference="29" dependencies="" />
  </ModelStructure>
</fmiModelDescription>
