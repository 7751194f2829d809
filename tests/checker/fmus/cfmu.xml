<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="CFmu" guid="{5c0ffee0-0000-4000-8000-000000000001}"
  description="checker test FMU in C: x' = 1 + u, y = gain x + u" generationTool="tests/checker/fmus/cfmu.c"
  variableNamingConvention="structured">
  <CoSimulation modelIdentifier="CFmu" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="x0" valueReference="0" causality="parameter" variability="fixed" initial="exact"
      description="initial state"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="1" causality="parameter" variability="tunable" initial="exact"
      description="output gain"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" description="rate input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="3" causality="output" initial="exact" description="state"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="4" causality="output" initial="exact" description="gain x + u"><Real start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies="3"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
