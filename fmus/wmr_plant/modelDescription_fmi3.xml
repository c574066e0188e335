<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="wmr_plant" instantiationToken="{7756b8db-690b-4a88-83a7-207052ab1e67}"
  description="Differential-drive wheeled mobile robot plant (Table 1, eq. 9-11), classical RK4"
  generationTool="wmr-hil fmubuild" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="wmr_plant" canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false" canSerializeFMUState="false"
    providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"/>
  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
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
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s" description="simulation time"/>
    <Float64 name="mass_kg" valueReference="1" causality="parameter" variability="fixed" unit="kg" start="15.0" description="m0: robot mass (Table 1)"/>
    <Float64 name="inertia_kgm2" valueReference="2" causality="parameter" variability="fixed" unit="kg.m2" start="2.5" description="I0: yaw inertia (Table 1)"/>
    <Float64 name="wheel_radius_m" valueReference="3" causality="parameter" variability="fixed" unit="m" start="0.1" description="r: wheel radius (Table 1)"/>
    <Float64 name="half_track_m" valueReference="4" causality="parameter" variability="fixed" unit="m" start="0.5" description="R: half the distance between the driven wheels (Table 1)"/>
    <Float64 name="x0_m" valueReference="5" causality="parameter" variability="fixed" unit="m" start="0.0" description="initial x"/>
    <Float64 name="y0_m" valueReference="6" causality="parameter" variability="fixed" unit="m" start="0.0" description="initial y"/>
    <Float64 name="theta0_rad" valueReference="7" causality="parameter" variability="fixed" unit="rad" start="0.0" description="initial heading"/>
    <Float64 name="v0_mps" valueReference="8" causality="parameter" variability="fixed" unit="m/s" start="0.0" description="initial wheel-side forward velocity"/>
    <Float64 name="omega0_radps" valueReference="9" causality="parameter" variability="fixed" unit="rad/s" start="0.0" description="initial wheel-side yaw rate"/>
    <Float64 name="rk4_step_s" valueReference="10" causality="parameter" variability="fixed" unit="s" start="0.001" description="largest internal RK4 sub-step; a communication step h is split into max(1, ceil(h/rk4_step_s - 1e-9)) equal sub-steps"/>
    <Float64 name="tau_left_Nm" valueReference="11" causality="input" variability="continuous" unit="N.m" start="0.0" description="left wheel torque (paper convention: left minus right yaws positive)"/>
    <Float64 name="tau_right_Nm" valueReference="12" causality="input" variability="continuous" unit="N.m" start="0.0" description="right wheel torque"/>
    <Float64 name="delta_mass_kg" valueReference="13" causality="input" variability="continuous" unit="kg" start="0.0" description="Delta m of eq. (10)"/>
    <Float64 name="delta_inertia_kgm2" valueReference="14" causality="input" variability="continuous" unit="kg.m2" start="0.0" description="Delta I of eq. (10)"/>
    <Float64 name="v_loss_frac" valueReference="15" causality="input" variability="continuous" unit="1" start="0.0" description="k_v: v_real = (1 - k_v) v (eq. 11)"/>
    <Float64 name="omega_loss_frac" valueReference="16" causality="input" variability="continuous" unit="1" start="0.0" description="k_w: omega_real = (1 - k_w) omega (eq. 11)"/>
    <Float64 name="x_m" valueReference="17" causality="output" variability="continuous" initial="calculated" unit="m" description="x position (moves with v_real)"/>
    <Float64 name="y_m" valueReference="18" causality="output" variability="continuous" initial="calculated" unit="m" description="y position"/>
    <Float64 name="theta_rad" valueReference="19" causality="output" variability="continuous" initial="calculated" unit="rad" description="heading (moves with omega_real)"/>
    <Float64 name="v_mps" valueReference="20" causality="output" variability="continuous" initial="calculated" unit="m/s" description="wheel-side forward velocity (state of eq. 9)"/>
    <Float64 name="omega_radps" valueReference="21" causality="output" variability="continuous" initial="calculated" unit="rad/s" description="wheel-side yaw rate (state of eq. 9)"/>
    <Float64 name="v_real_mps" valueReference="22" causality="output" variability="continuous" initial="calculated" unit="m/s" description="real forward velocity (1 - v_loss_frac) v"/>
    <Float64 name="omega_real_radps" valueReference="23" causality="output" variability="continuous" initial="calculated" unit="rad/s" description="real yaw rate (1 - omega_loss_frac) omega"/>
    <Float64 name="wheel_left_radps" valueReference="24" causality="output" variability="continuous" initial="calculated" unit="rad/s" description="left wheel speed (v + R omega)/r"/>
    <Float64 name="wheel_right_radps" valueReference="25" causality="output" variability="continuous" initial="calculated" unit="rad/s" description="right wheel speed (v - R omega)/r"/>
    <Float64 name="wheel_viscous_friction_nms" valueReference="26" causality="parameter" variability="fixed" unit="N.m.s/rad" start="0.0" description="viscous friction per wheel: b w_i (not in the paper; 0 = Table 1)"/>
    <Float64 name="wheel_coulomb_friction_nm" valueReference="27" causality="parameter" variability="fixed" unit="N.m" start="0.0" description="Coulomb friction per wheel: tau_c w_i / sqrt(w_i^2 + w_s^2) (not in the paper; 0 = Table 1)"/>
    <Float64 name="coulomb_smoothing_radps" valueReference="28" causality="parameter" variability="fixed" unit="rad/s" start="0.05" description="w_s of the smooth Coulomb sign (wheel speed); must be &gt; 0"/>
    <Float64 name="motor_time_constant_s" valueReference="29" causality="parameter" variability="fixed" unit="s" start="0.0" description="first-order lag of each motor torque behind its command (0 = none)"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="17" dependencies=""/>
    <Output valueReference="18" dependencies=""/>
    <Output valueReference="19" dependencies=""/>
    <Output valueReference="20" dependencies=""/>
    <Output valueReference="21" dependencies=""/>
    <Output valueReference="22" dependencies="15"/>
    <Output valueReference="23" dependencies="16"/>
    <Output valueReference="24" dependencies=""/>
    <Output valueReference="25" dependencies=""/>
    <InitialUnknown valueReference="17"/>
    <InitialUnknown valueReference="18"/>
    <InitialUnknown valueReference="19"/>
    <InitialUnknown valueReference="20"/>
    <InitialUnknown valueReference="21"/>
    <InitialUnknown valueReference="22"/>
    <InitialUnknown valueReference="23"/>
    <InitialUnknown valueReference="24"/>
    <InitialUnknown valueReference="25"/>
  </ModelStructure>
</fmiModelDescription>
