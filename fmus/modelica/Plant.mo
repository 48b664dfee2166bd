model Plant
  "End-effector impedance plant, eq. (1) of the paper: M_d*der(v) + K_D*v + K_P*x = u - fe"
  // Directions: 1 = normal to the surface (depth), 2 = parallel to it. SI units.
  // Defaults: the split of the paper's Sec. IV-A matrix A into plant (1) and a linear contact
  // environment with k_e = 2 N/m, d_e = 1 N.s/m (escmrac.controllers.presets).
  parameter Real M_d[2, 2](each unit = "kg") = [1, 0; 0, 1] "Desired inertia matrix M_d";
  parameter Real K_D[2, 2](each unit = "N.s/m") = [1, 1.4; 1.25, 1.5] "Desired damping matrix K_D";
  parameter Real K_P[2, 2](each unit = "N/m") = [1.6, 1.2; 2.25, 1.75] "Desired stiffness matrix K_P";
  parameter Real x_start[4](unit = {"m", "m/s", "m", "m/s"}) = {0, 0, 0, 0} "Initial state [x1, v1, x2, v2] (m, m/s) at the start time";
  input Real u1(unit = "N", start = 0) "Control force, direction 1";
  input Real u2(unit = "N", start = 0) "Control force, direction 2";
  input Real fe1(unit = "N", start = 0) "Environment force on the tool, direction 1";
  input Real fe2(unit = "N", start = 0) "Environment force on the tool, direction 2";
  output Real x1(unit = "m") "Position, direction 1";
  output Real v1(unit = "m/s") "Velocity, direction 1";
  output Real x2(unit = "m") "Position, direction 2";
  output Real v2(unit = "m/s") "Velocity, direction 2";
  output Real a1(unit = "m/s2") "Acceleration, direction 1";
  output Real a2(unit = "m/s2") "Acceleration, direction 2";
initial equation
  // (not start = x_start[k]: pymoca 0.12.0 drops the subscript of a start binding)
  x1 = x_start[1];
  v1 = x_start[2];
  x2 = x_start[3];
  v2 = x_start[4];
equation
  der(x1) = v1;
  der(x2) = v2;
  der(v1) = a1;
  der(v2) = a2;
  // Eq. (1), implicit in the accelerations (written out row by row: pymoca 0.12.0
  // does not take the array form M_d*{a1, a2} = ...); the tool solves the 2x2 system.
  M_d[1, 1]*a1 + M_d[1, 2]*a2 = u1 - fe1 - (K_D[1, 1]*v1 + K_D[1, 2]*v2) - (K_P[1, 1]*x1 + K_P[1, 2]*x2);
  M_d[2, 1]*a1 + M_d[2, 2]*a2 = u2 - fe2 - (K_D[2, 1]*v1 + K_D[2, 2]*v2) - (K_P[2, 1]*x1 + K_P[2, 2]*x2);
  annotation(
    experiment(StartTime = 0, StopTime = 20, Interval = 0.001),
    Documentation(info = "<html><p>Impedance plant of eq. (1)/(4) without the environment.
Port and parameter names follow the escmrac port contract (docs/fmus.md).</p></html>"));
end Plant;
