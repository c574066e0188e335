<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="wmr_plant" guid="{7756b8db-690b-4a88-83a7-207052ab1e67}"
  description="Differential-drive wheeled mobile robot plant (Table 1, eq. 9-11), classical RK4"
  generationTool="wmr-hil fmubuild" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="wmr_plant" canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="wmr_plant.c"/>
      <File name="fmi2_wrapper.c"/>
    </SourceFiles>
  </CoSimulation>
  <ModelExchange modelIdentifier="wmr_plant" canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false"
    providesDirectionalDerivative="false" completedIntegratorStepNotNeeded="true">
    <SourceFiles>
      <File name="wmr_plant.c"/>
      <File name="fmi2_wrapper.c"/>
    </SourceFiles>
  </ModelExchange>
  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad/s2"><BaseUnit rad="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
    <Unit name="1"/>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="errors (always logged)"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous" description="simulation time"><Real unit="s"/></ScalarVariable>
    <ScalarVariable name="mass_kg" valueReference="1" causality="parameter" variability="fixed" initial="exact" description="m0: robot mass (Table 1)"><Real unit="kg" start="15.0"/></ScalarVariable>
    <ScalarVariable name="inertia_kgm2" valueReference="2" causality="parameter" variability="fixed" initial="exact" description="I0: yaw inertia (Table 1)"><Real unit="kg.m2" start="2.5"/></ScalarVariable>
    <ScalarVariable name="wheel_radius_m" valueReference="3" causality="parameter" variability="fixed" initial="exact" description="r: wheel radius (Table 1)"><Real unit="m" start="0.1"/></ScalarVariable>
    <ScalarVariable name="half_track_m" valueReference="4" causality="parameter" variability="fixed" initial="exact" description="R: half the distance between the driven wheels (Table 1)"><Real unit="m" start="0.5"/></ScalarVariable>
    <ScalarVariable name="x0_m" valueReference="5" causality="parameter" variability="fixed" initial="exact" description="initial x"><Real unit="m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="y0_m" valueReference="6" causality="parameter" variability="fixed" initial="exact" description="initial y"><Real unit="m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="theta0_rad" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="initial heading"><Real unit="rad" start="0.0"/></ScalarVariable>
    <ScalarVariable name="v0_mps" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="initial wheel-side forward velocity"><Real unit="m/s" start="0.0"/></ScalarVariable>
    <ScalarVariable name="omega0_radps" valueReference="9" causality="parameter" variability="fixed" initial="exact" description="initial wheel-side yaw rate"><Real unit="rad/s" start="0.0"/></ScalarVariable>
    <ScalarVariable name="rk4_step_s" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="largest internal RK4 sub-step; a communication step h is split into max(1, ceil(h/rk4_step_s - 1e-9)) equal sub-steps"><Real unit="s" start="0.001"/></ScalarVariable>
    <ScalarVariable name="tau_left_Nm" valueReference="11" causality="input" variability="continuous" description="left wheel torque (paper convention: left minus right yaws positive)"><Real unit="N.m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="tau_right_Nm" valueReference="12" causality="input" variability="continuous" description="right wheel torque"><Real unit="N.m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="delta_mass_kg" valueReference="13" causality="input" variability="continuous" description="Delta m of eq. (10)"><Real unit="kg" start="0.0"/></ScalarVariable>
    <ScalarVariable name="delta_inertia_kgm2" valueReference="14" causality="input" variability="continuous" description="Delta I of eq. (10)"><Real unit="kg.m2" start="0.0"/></ScalarVariable>
    <ScalarVariable name="v_loss_frac" valueReference="15" causality="input" variability="continuous" description="k_v: v_real = (1 - k_v) v (eq. 11)"><Real unit="1" start="0.0"/></ScalarVariable>
    <ScalarVariable name="omega_loss_frac" valueReference="16" causality="input" variability="continuous" description="k_w: omega_real = (1 - k_w) omega (eq. 11)"><Real unit="1" start="0.0"/></ScalarVariable>
    <ScalarVariable name="x_m" valueReference="17" causality="output" variability="continuous" initial="calculated" description="x position (moves with v_real)"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="y_m" valueReference="18" causality="output" variability="continuous" initial="calculated" description="y position"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="theta_rad" valueReference="19" causality="output" variability="continuous" initial="calculated" description="heading (moves with omega_real)"><Real unit="rad"/></ScalarVariable>
    <ScalarVariable name="v_mps" valueReference="20" causality="output" variability="continuous" initial="calculated" description="wheel-side forward velocity (state of eq. 9)"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="omega_radps" valueReference="21" causality="output" variability="continuous" initial="calculated" description="wheel-side yaw rate (state of eq. 9)"><Real unit="rad/s"/></ScalarVariable>
    <ScalarVariable name="v_real_mps" valueReference="22" causality="output" variability="continuous" initial="calculated" description="real forward velocity (1 - v_loss_frac) v"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="omega_real_radps" valueReference="23" causality="output" variability="continuous" initial="calculated" description="real yaw rate (1 - omega_loss_frac) omega"><Real unit="rad/s"/></ScalarVariable>
    <ScalarVariable name="wheel_left_radps" valueReference="24" causality="output" variability="continuous" initial="calculated" description="left wheel speed (v + R omega)/r"><Real unit="rad/s"/></ScalarVariable>
    <ScalarVariable name="wheel_right_radps" valueReference="25" causality="output" variability="continuous" initial="calculated" description="right wheel speed (v - R omega)/r"><Real unit="rad/s"/></ScalarVariable>
    <ScalarVariable name="wheel_viscous_friction_nms" valueReference="26" causality="parameter" variability="fixed" initial="exact" description="viscous friction per wheel: b w_i (not in the paper; 0 = Table 1)"><Real unit="N.m.s/rad" start="0.0"/></ScalarVariable>
    <ScalarVariable name="wheel_coulomb_friction_nm" valueReference="27" causality="parameter" variability="fixed" initial="exact" description="Coulomb friction per wheel: tau_c w_i / sqrt(w_i^2 + w_s^2) (not in the paper; 0 = Table 1)"><Real unit="N.m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="coulomb_smoothing_radps" valueReference="28" causality="parameter" variability="fixed" initial="exact" description="w_s of the smooth Coulomb sign (wheel speed); must be &gt; 0"><Real unit="rad/s" start="0.05"/></ScalarVariable>
    <ScalarVariable name="motor_time_constant_s" valueReference="29" causality="parameter" variability="fixed" initial="exact" description="first-order lag of each motor torque behind its command (0 = none)"><Real unit="s" start="0.0"/></ScalarVariable>
    <ScalarVariable name="der(x_m)" valueReference="30" causality="local" variability="continuous" initial="calculated" description="Model Exchange: x' = (1 - v_loss_frac) v cos(theta)"><Real unit="m/s" derivative="18"/></ScalarVariable>
    <ScalarVariable name="der(y_m)" valueReference="31" causality="local" variability="continuous" initial="calculated" description="Model Exchange: y' = (1 - v_loss_frac) v sin(theta)"><Real unit="m/s" derivative="19"/></ScalarVariable>
    <ScalarVariable name="der(theta_rad)" valueReference="32" causality="local" variability="continuous" initial="calculated" description="Model Exchange: theta' = (1 - omega_loss_frac) omega"><Real unit="rad/s" derivative="20"/></ScalarVariable>
    <ScalarVariable name="der(v_mps)" valueReference="33" causality="local" variability="continuous" initial="calculated" description="Model Exchange: v' (eq. 9-10, friction)"><Real unit="m/s2" derivative="21"/></ScalarVariable>
    <ScalarVariable name="der(omega_radps)" valueReference="34" causality="local" variability="continuous" initial="calculated" description="Model Exchange: omega' (eq. 9-10, friction)"><Real unit="rad/s2" derivative="22"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies="16"/>
      <Unknown index="24" dependencies="17"/>
      <Unknown index="25" dependencies=""/>
      <Unknown index="26" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
