<?xml version="1.0" encoding="UTF-8"?>
<!-- The water tank of tank.c (fuzzytune's FMU plant tests): FMI 2.0 co-simulation. -->
<fmiModelDescription
  fmiVersion="2.0"
  modelName="tank"
  guid="{5d9f4a8e-7c3b-4e2a-9f1d-22b6a0c4e7d1}"
  description="Water tank (MATLAB's sltank): A dh/dt = b v - a sqrt(h), dv/dt = valve rate"
  generationTool="fuzzytune tests (hand-written C)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="tank"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false"/>
  <DefaultExperiment startTime="0.0" stopTime="60.0" stepSize="0.5"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="valve" valueReference="0" causality="input" variability="continuous" description="valve opening rate, 1/s (limited to +-1)"><Real start="0.0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="level" valueReference="1" causality="output" variability="continuous" initial="calculated" description="setpoint - h, m"><Real/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="rate" valueReference="2" causality="output" variability="continuous" initial="calculated" description="dh/dt, m/s"><Real/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="error" valueReference="3" causality="output" variability="continuous" initial="calculated" description="setpoint - h, m"><Real/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="setpoint" valueReference="4" causality="output" variability="continuous" initial="calculated" description="the parameter sp, m"><Real/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="h" valueReference="5" causality="output" variability="continuous" initial="calculated" description="level, m"><Real/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="valve_opening" valueReference="6" causality="output" variability="continuous" initial="calculated" description="valve opening in [0, 1]"><Real/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="A" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="cross-section, m2"><Real start="20.0"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="b" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="inflow at a full opening, m3/s"><Real start="5.0"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="a" valueReference="9" causality="parameter" variability="fixed" initial="exact" description="outflow coefficient, m2.5/s"><Real start="2.0"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="h0" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="start level when seed is 0, m"><Real start="1.0"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="max_step_s" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="largest internal RK4 step, s"><Real start="0.01"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="sp" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="setpoint, m"><Real start="1.0"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="seed" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="above 0: the start level is drawn from [0.4, 1.6) by this seed"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
