<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Zephyr DD-2" guid="{5e1d2a40-7c1b-4f0e-9a55-2d2d2f0c0a02}"
  description="Third-party-style differential drive (test fixture): structured dotted names, mm / deg / rpm / mN.m, usual wheel convention, right motor mounted mirrored, heading wrapped to (-180, 180] deg, no plant-side inputs"
  generationTool="hand-written (wmr-hil tests)" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="zephyr_dd2" canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="zephyr_dd2.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="ms"><BaseUnit s="1" factor="0.001"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
    <Unit name="mm/s"><BaseUnit m="1" s="-1" factor="0.001"/></Unit>
    <Unit name="deg"><BaseUnit rad="1" factor="0.017453292519943295"/></Unit>
    <Unit name="deg/s"><BaseUnit rad="1" s="-1" factor="0.017453292519943295"/></Unit>
    <Unit name="rpm"><BaseUnit rad="1" s="-1" factor="0.10471975511965977"/></Unit>
    <Unit name="mN.m"><BaseUnit kg="1" m="2" s="-2" factor="0.001"/></Unit>
    <Unit name="1"/>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="errors (always logged)"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real unit="s"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="chassis.mass" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real unit="kg" start="15.0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="chassis.inertia" valueReference="2" causality="parameter" variability="fixed" initial="exact" description="yaw inertia about the centre"><Real unit="kg.m2" start="2.5"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="wheel.radius" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real unit="mm" start="100.0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="wheel.separation" valueReference="4" causality="parameter" variability="fixed" initial="exact" description="distance between the wheel contact points (2 R)"><Real unit="mm" start="1000.0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="init.x" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real unit="mm" start="0.0"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="init.y" valueReference="6" causality="parameter" variability="fixed" initial="exact"><Real unit="mm" start="0.0"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="init.yaw" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="counter-clockwise from +x"><Real unit="deg" start="0.0"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="solver.step" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="fixed internal RK4 step"><Real unit="ms" start="0.25"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="drive.left.torque" valueReference="10" causality="input" variability="continuous"><Real unit="mN.m" start="0.0"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="drive.right.torque" valueReference="11" causality="input" variability="continuous" description="the right motor is mounted mirrored: a positive torque drives its wheel backwards"><Real unit="mN.m" start="0.0"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="env.slope" valueReference="12" causality="input" variability="continuous" description="ground slope along the heading, uphill positive"><Real unit="deg" start="0.0"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="pos.x" valueReference="20" causality="output" variability="continuous" initial="calculated"><Real unit="mm"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="pos.y" valueReference="21" causality="output" variability="continuous" initial="calculated"><Real unit="mm"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="pos.yaw" valueReference="22" causality="output" variability="continuous" initial="calculated" description="counter-clockwise from +x, wrapped to (-180, 180]"><Real unit="deg"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="odom.v" valueReference="23" causality="output" variability="continuous" initial="calculated"><Real unit="mm/s"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="odom.yawRate" valueReference="24" causality="output" variability="continuous" initial="calculated"><Real unit="deg/s"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="wheel.left.speed" valueReference="25" causality="output" variability="continuous" initial="calculated"><Real unit="rpm"/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="wheel.right.speed" valueReference="26" causality="output" variability="continuous" initial="calculated" description="mirrored: negative when the robot drives forward"><Real unit="rpm"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="info.wheelCount" valueReference="30" causality="output" variability="constant" initial="exact"><Real unit="1" start="2.0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
