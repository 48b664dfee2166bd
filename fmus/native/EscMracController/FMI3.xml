<?xml version='1.0' encoding='UTF-8'?>
<fmiModelDescription fmiVersion="3.0" modelName="EscMracController" instantiationToken="{13a39781-e6c5-5785-8be1-5c1af22306d8}" description="MIMO ESC-MRAC (Sec. III-B): computed-torque law (8)-(9) with parameters tuned by perturbation extremum seeking (10)-(12) on the cost (13)" author="escmrac contributors" version="0.1.0" license="MIT" generationTool="escmrac 0.1.0 (native C)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="EscMracController" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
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
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2" />
    </Unit>
    <Unit name="N.s/m">
      <BaseUnit kg="1" s="-1" />
    </Unit>
    <Unit name="N/(m3.s)">
      <BaseUnit kg="1" m="-2" s="-3" />
    </Unit>
    <Unit name="N/m">
      <BaseUnit kg="1" s="-2" />
    </Unit>
    <Unit name="N/m3">
      <BaseUnit kg="1" m="-2" s="-2" />
    </Unit>
    <Unit name="kg">
      <BaseUnit kg="1" />
    </Unit>
    <Unit name="kg/(m2.s)">
      <BaseUnit kg="1" m="-2" s="-1" />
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
    <Unit name="m2">
      <BaseUnit m="2" />
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1" />
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1" />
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
    <Boolean name="mimo" valueReference="0" description="true: MIMO ESC-MRAC (all ten loops on the global J); false: SISO baseline (per direction, no coupling terms a3, a4, a8, a9)" causality="parameter" variability="fixed" initial="exact" start="true" />
    <Float64 name="omega[0]" valueReference="1" description="dither frequency omega_j (Sec. IV-A); loop j = 0 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="100.0" />
    <Float64 name="omega[1]" valueReference="2" description="dither frequency omega_j (Sec. IV-A); loop j = 1 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="8.0" />
    <Float64 name="omega[2]" valueReference="3" description="dither frequency omega_j (Sec. IV-A); loop j = 2 (regressor z1)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="14.0" />
    <Float64 name="omega[3]" valueReference="4" description="dither frequency omega_j (Sec. IV-A); loop j = 3 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="110.0" />
    <Float64 name="omega[4]" valueReference="5" description="dither frequency omega_j (Sec. IV-A); loop j = 4 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="85.0" />
    <Float64 name="omega[5]" valueReference="6" description="dither frequency omega_j (Sec. IV-A); loop j = 5 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="15.0" />
    <Float64 name="omega[6]" valueReference="7" description="dither frequency omega_j (Sec. IV-A); loop j = 6 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="8.0" />
    <Float64 name="omega[7]" valueReference="8" description="dither frequency omega_j (Sec. IV-A); loop j = 7 (regressor z2)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="14.0" />
    <Float64 name="omega[8]" valueReference="9" description="dither frequency omega_j (Sec. IV-A); loop j = 8 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="60.0" />
    <Float64 name="omega[9]" valueReference="10" description="dither frequency omega_j (Sec. IV-A); loop j = 9 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="50.0" />
    <Float64 name="c[0]" valueReference="11" description="dither amplitude c_j (Sec. IV-A); loop j = 0 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.3" />
    <Float64 name="c[1]" valueReference="12" description="dither amplitude c_j (Sec. IV-A); loop j = 1 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.2" />
    <Float64 name="c[2]" valueReference="13" description="dither amplitude c_j (Sec. IV-A); loop j = 2 (regressor z1)" causality="parameter" variability="fixed" initial="exact" unit="kg" start="0.2" />
    <Float64 name="c[3]" valueReference="14" description="dither amplitude c_j (Sec. IV-A); loop j = 3 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.2" />
    <Float64 name="c[4]" valueReference="15" description="dither amplitude c_j (Sec. IV-A); loop j = 4 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.2" />
    <Float64 name="c[5]" valueReference="16" description="dither amplitude c_j (Sec. IV-A); loop j = 5 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.2" />
    <Float64 name="c[6]" valueReference="17" description="dither amplitude c_j (Sec. IV-A); loop j = 6 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.2" />
    <Float64 name="c[7]" valueReference="18" description="dither amplitude c_j (Sec. IV-A); loop j = 7 (regressor z2)" causality="parameter" variability="fixed" initial="exact" unit="kg" start="0.2" />
    <Float64 name="c[8]" valueReference="19" description="dither amplitude c_j (Sec. IV-A); loop j = 8 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.2" />
    <Float64 name="c[9]" valueReference="20" description="dither amplitude c_j (Sec. IV-A); loop j = 9 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.2" />
    <Float64 name="g[0]" valueReference="21" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 0 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="N/(m3.s)" start="100000000.0" />
    <Float64 name="g[1]" valueReference="22" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 1 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="N/m3" start="100000000.0" />
    <Float64 name="g[2]" valueReference="23" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 2 (regressor z1)" causality="parameter" variability="fixed" initial="exact" unit="kg/(m2.s)" start="100000000.0" />
    <Float64 name="g[3]" valueReference="24" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 3 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="N/(m3.s)" start="100000000.0" />
    <Float64 name="g[4]" valueReference="25" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 4 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="N/m3" start="100000000.0" />
    <Float64 name="g[5]" valueReference="26" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 5 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="N/(m3.s)" start="100000000.0" />
    <Float64 name="g[6]" valueReference="27" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 6 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="N/m3" start="100000000.0" />
    <Float64 name="g[7]" valueReference="28" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 7 (regressor z2)" causality="parameter" variability="fixed" initial="exact" unit="kg/(m2.s)" start="100000000.0" />
    <Float64 name="g[8]" valueReference="29" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 8 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="N/(m3.s)" start="100000000.0" />
    <Float64 name="g[9]" valueReference="30" description="compensator gain g_j of C_j(s) = -g_j (1 + d_j s)/s, eq. (10); loop j = 9 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="N/m3" start="100000000.0" />
    <Float64 name="d[0]" valueReference="31" description="compensator zero d_j of eq. (10); loop j = 0 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[1]" valueReference="32" description="compensator zero d_j of eq. (10); loop j = 1 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[2]" valueReference="33" description="compensator zero d_j of eq. (10); loop j = 2 (regressor z1)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[3]" valueReference="34" description="compensator zero d_j of eq. (10); loop j = 3 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[4]" valueReference="35" description="compensator zero d_j of eq. (10); loop j = 4 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[5]" valueReference="36" description="compensator zero d_j of eq. (10); loop j = 5 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[6]" valueReference="37" description="compensator zero d_j of eq. (10); loop j = 6 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[7]" valueReference="38" description="compensator zero d_j of eq. (10); loop j = 7 (regressor z2)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[8]" valueReference="39" description="compensator zero d_j of eq. (10); loop j = 8 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="d[9]" valueReference="40" description="compensator zero d_j of eq. (10); loop j = 9 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.0" />
    <Float64 name="phi[0]" valueReference="41" description="demodulation phase phi_j (used if not auto_phi); loop j = 0 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.520837931073" />
    <Float64 name="phi[1]" valueReference="42" description="demodulation phase phi_j (used if not auto_phi); loop j = 1 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.012197011451" />
    <Float64 name="phi[2]" valueReference="43" description="demodulation phase phi_j (used if not auto_phi); loop j = 2 (regressor z1)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.227772386374" />
    <Float64 name="phi[3]" valueReference="44" description="demodulation phase phi_j (used if not auto_phi); loop j = 3 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.525373047373" />
    <Float64 name="phi[4]" valueReference="45" description="demodulation phase phi_j (used if not auto_phi); loop j = 4 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.512040504079" />
    <Float64 name="phi[5]" valueReference="46" description="demodulation phase phi_j (used if not auto_phi); loop j = 5 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.249045772398" />
    <Float64 name="phi[6]" valueReference="47" description="demodulation phase phi_j (used if not auto_phi); loop j = 6 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.012197011451" />
    <Float64 name="phi[7]" valueReference="48" description="demodulation phase phi_j (used if not auto_phi); loop j = 7 (regressor z2)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.227772386374" />
    <Float64 name="phi[8]" valueReference="49" description="demodulation phase phi_j (used if not auto_phi); loop j = 8 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.487655094906" />
    <Float64 name="phi[9]" valueReference="50" description="demodulation phase phi_j (used if not auto_phi); loop j = 9 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="1.471127674304" />
    <Float64 name="a_hat_start[0]" valueReference="51" description="initial estimate a_hat_j(0); loop j = 0 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="1.5" />
    <Float64 name="a_hat_start[1]" valueReference="52" description="initial estimate a_hat_j(0); loop j = 1 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.0" />
    <Float64 name="a_hat_start[2]" valueReference="53" description="initial estimate a_hat_j(0); loop j = 2 (regressor z1)" causality="parameter" variability="fixed" initial="exact" unit="kg" start="0.7" />
    <Float64 name="a_hat_start[3]" valueReference="54" description="initial estimate a_hat_j(0); loop j = 3 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.0" />
    <Float64 name="a_hat_start[4]" valueReference="55" description="initial estimate a_hat_j(0); loop j = 4 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.0" />
    <Float64 name="a_hat_start[5]" valueReference="56" description="initial estimate a_hat_j(0); loop j = 5 (regressor x2)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="1.5" />
    <Float64 name="a_hat_start[6]" valueReference="57" description="initial estimate a_hat_j(0); loop j = 6 (regressor dx2/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="1.0" />
    <Float64 name="a_hat_start[7]" valueReference="58" description="initial estimate a_hat_j(0); loop j = 7 (regressor z2)" causality="parameter" variability="fixed" initial="exact" unit="kg" start="0.7" />
    <Float64 name="a_hat_start[8]" valueReference="59" description="initial estimate a_hat_j(0); loop j = 8 (regressor x1)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.0" />
    <Float64 name="a_hat_start[9]" valueReference="60" description="initial estimate a_hat_j(0); loop j = 9 (regressor dx1/dt)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.0" />
    <Float64 name="beta[0]" valueReference="61" description="error-dynamics gain beta_0 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s2" start="25.0" />
    <Float64 name="beta[1]" valueReference="62" description="error-dynamics gain beta_1 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s" start="10.0" />
    <Float64 name="beta[2]" valueReference="63" description="error-dynamics gain beta_2 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s2" start="0.0" />
    <Float64 name="beta[3]" valueReference="64" description="error-dynamics gain beta_3 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s" start="0.0" />
    <Float64 name="beta[4]" valueReference="65" description="error-dynamics gain beta_4 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s2" start="25.0" />
    <Float64 name="beta[5]" valueReference="66" description="error-dynamics gain beta_5 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s" start="10.0" />
    <Float64 name="beta[6]" valueReference="67" description="error-dynamics gain beta_6 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s2" start="0.0" />
    <Float64 name="beta[7]" valueReference="68" description="error-dynamics gain beta_7 of eq. (9)" causality="parameter" variability="fixed" initial="exact" unit="1/s" start="0.0" />
    <Float64 name="q[1]" valueReference="69" description="cost weight q_1 of eq. (13)" causality="parameter" variability="fixed" initial="exact" unit="1" start="1.0" />
    <Float64 name="q[2]" valueReference="70" description="cost weight q_2 of eq. (13)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.2" />
    <Float64 name="q[3]" valueReference="71" description="cost weight q_3 of eq. (13)" causality="parameter" variability="fixed" initial="exact" unit="1" start="1.0" />
    <Float64 name="q[4]" valueReference="72" description="cost weight q_4 of eq. (13)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.2" />
    <Boolean name="auto_phi" valueReference="73" description="design phi_j from beta, q, omega at initialization (phi_j = -(arg H_j(i omega_j) - arg H_j(0))); phi[j] ignored" causality="parameter" variability="fixed" initial="exact" start="true" />
    <Boolean name="distinct_loops" valueReference="74" description="true: loops sharing a frequency get a quadrature dither (sin for the first, cos for the second) so that they move independently" causality="parameter" variability="fixed" initial="exact" start="false" />
    <Float64 name="u_max" valueReference="75" description="saturation |u_i| &lt;= u_max (INF: none)" causality="parameter" variability="fixed" initial="exact" unit="N" start="INF" />
    <Float64 name="j_max" valueReference="76" description="alarm bound on J" causality="parameter" variability="fixed" initial="exact" unit="m2" start="0.01" />
    <Float64 name="a_hat_max" valueReference="77" description="bound on every |a_hat_j| (in a_j's unit): clipped and alarmed" causality="parameter" variability="fixed" initial="exact" start="1000.0" />
    <Boolean name="adapt" valueReference="78" description="false: fixed law with a_check = a_hat(0) + dither (no adaptation)" causality="parameter" variability="fixed" initial="exact" start="true" />
    <Float64 name="pd_kp[1]" valueReference="79" description="superposed PD positional gain K_p, direction 1 (Sec. IV-B)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.0" />
    <Float64 name="pd_kp[2]" valueReference="80" description="superposed PD positional gain K_p, direction 2 (Sec. IV-B)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.0" />
    <Float64 name="pd_kd[1]" valueReference="81" description="superposed PD velocity gain K_d, direction 1 (Sec. IV-B)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.0" />
    <Float64 name="pd_kd[2]" valueReference="82" description="superposed PD velocity gain K_d, direction 2 (Sec. IV-B)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.0" />
    <Float64 name="x1" valueReference="83" description="measured position, direction 1" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v1" valueReference="84" description="measured velocity, direction 1" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="x2" valueReference="85" description="measured position, direction 2" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v2" valueReference="86" description="measured velocity, direction 2" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="x1_ref" valueReference="87" description="reference position, direction 1" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v1_ref" valueReference="88" description="reference velocity, direction 1" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="a1_ref" valueReference="89" description="reference acceleration, direction 1" causality="input" variability="continuous" unit="m/s2" start="0.0" />
    <Float64 name="x2_ref" valueReference="90" description="reference position, direction 2" causality="input" variability="continuous" unit="m" start="0.0" />
    <Float64 name="v2_ref" valueReference="91" description="reference velocity, direction 2" causality="input" variability="continuous" unit="m/s" start="0.0" />
    <Float64 name="a2_ref" valueReference="92" description="reference acceleration, direction 2" causality="input" variability="continuous" unit="m/s2" start="0.0" />
    <Float64 name="u1" valueReference="93" description="control force u1 of eq. (8), held over the step" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Float64 name="u2" valueReference="94" description="control force u2 of eq. (8), held over the step" causality="output" variability="continuous" initial="calculated" unit="N" />
    <Float64 name="J" valueReference="95" description="cost J = J1 + J2 of eq. (13)" causality="output" variability="continuous" initial="calculated" unit="m2" />
    <Float64 name="a_hat[0]" valueReference="96" description="estimate a_hat_0 (regressor x1)" causality="output" variability="continuous" initial="calculated" unit="N/m" />
    <Float64 name="a_hat[1]" valueReference="97" description="estimate a_hat_1 (regressor dx1/dt)" causality="output" variability="continuous" initial="calculated" unit="N.s/m" />
    <Float64 name="a_hat[2]" valueReference="98" description="estimate a_hat_2 (regressor z1)" causality="output" variability="continuous" initial="calculated" unit="kg" />
    <Float64 name="a_hat[3]" valueReference="99" description="estimate a_hat_3 (regressor x2)" causality="output" variability="continuous" initial="calculated" unit="N/m" />
    <Float64 name="a_hat[4]" valueReference="100" description="estimate a_hat_4 (regressor dx2/dt)" causality="output" variability="continuous" initial="calculated" unit="N.s/m" />
    <Float64 name="a_hat[5]" valueReference="101" description="estimate a_hat_5 (regressor x2)" causality="output" variability="continuous" initial="calculated" unit="N/m" />
    <Float64 name="a_hat[6]" valueReference="102" description="estimate a_hat_6 (regressor dx2/dt)" causality="output" variability="continuous" initial="calculated" unit="N.s/m" />
    <Float64 name="a_hat[7]" valueReference="103" description="estimate a_hat_7 (regressor z2)" causality="output" variability="continuous" initial="calculated" unit="kg" />
    <Float64 name="a_hat[8]" valueReference="104" description="estimate a_hat_8 (regressor x1)" causality="output" variability="continuous" initial="calculated" unit="N/m" />
    <Float64 name="a_hat[9]" valueReference="105" description="estimate a_hat_9 (regressor dx1/dt)" causality="output" variability="continuous" initial="calculated" unit="N.s/m" />
    <Int32 name="alarm" valueReference="106" description="bitwise OR: 1 J &gt; j_max, 2 |a_hat| at a_hat_max, 4 non-finite input, 8 u saturated" causality="output" variability="discrete" initial="calculated" />
    <Float64 name="time" valueReference="107" causality="independent" variability="continuous" unit="s" description="simulation time" />
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="93" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="94" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="95" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="96" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="97" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="98" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="99" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="100" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="101" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="102" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="103" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="104" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="105" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <Output valueReference="106" dependencies="83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="93" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="94" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="95" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="96" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="97" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="98" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="99" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="100" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="101" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="102" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="103" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="104" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="105" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
    <InitialUnknown valueReference="106" dependencies="0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91 92" />
  </ModelStructure>
</fmiModelDescription>
