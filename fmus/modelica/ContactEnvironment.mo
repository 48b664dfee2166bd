model ContactEnvironment
  "Linear plasticine contact of Sec. II-A: fe = K_e*x + D_e*der(x) with K_e = k_e*I, D_e = d_e*I"
  parameter Real k_e(unit = "N/m") = 2 "Contact stiffness k_e";
  parameter Real d_e(unit = "N.s/m") = 1 "Contact damping d_e";
  input Real x1(unit = "m", start = 0) "Position, direction 1";
  input Real v1(unit = "m/s", start = 0) "Velocity, direction 1";
  input Real x2(unit = "m", start = 0) "Position, direction 2";
  input Real v2(unit = "m/s", start = 0) "Velocity, direction 2";
  output Real fe1(unit = "N") "Contact force on the tool, direction 1";
  output Real fe2(unit = "N") "Contact force on the tool, direction 2";
equation
  fe1 = k_e*x1 + d_e*v1;
  fe2 = k_e*x2 + d_e*v2;
  annotation(experiment(StartTime = 0, StopTime = 20, Interval = 0.001));
end ContactEnvironment;
