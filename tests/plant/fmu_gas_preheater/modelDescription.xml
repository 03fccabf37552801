<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="gas_preheater" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
  description="Gas preheater (autoctl test FMU)" generationTool="autoctl tests" numberOfEventIndicators="0"
  variableNamingConvention="flat">
  <ModelExchange modelIdentifier="gas_preheater" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="kg"/><Unit name="K"/><Unit name="kg/s"/><Unit name="W"/><Unit name="Pa"/><Unit name="kg/s2"/><Unit name="K/s"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="100"/>
  <ModelVariables>
    <ScalarVariable name="m" valueReference="0" causality="local" variability="continuous" initial="exact"
      description="gas mass in the header"><Real unit="kg" start="503.62671570769004" nominal="503.6267"/></ScalarVariable>
    <ScalarVariable name="der(m)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="T_gas" valueReference="1" causality="local" variability="continuous" initial="exact"
      description="gas temperature in the header"><Real unit="K" start="573.15" nominal="573.15"/></ScalarVariable>
    <ScalarVariable name="der(T_gas)" valueReference="3" causality="local" variability="continuous" initial="calculated"><Real derivative="3"/></ScalarVariable>
    <ScalarVariable name="m_out" valueReference="4" causality="input" variability="continuous" description="outlet mass flow"><Real unit="kg/s" start="100.0"/></ScalarVariable>
    <ScalarVariable name="Q" valueReference="5" causality="input" variability="continuous" description="heat input"><Real unit="W" start="81200000.0"/></ScalarVariable>
    <ScalarVariable name="m_in" valueReference="6" causality="input" variability="continuous" description="inlet mass flow"><Real unit="kg/s" start="100.0"/></ScalarVariable>
    <ScalarVariable name="T_in" valueReference="7" causality="input" variability="continuous" description="inlet temperature"><Real unit="K" start="293.15"/></ScalarVariable>
    <ScalarVariable name="P" valueReference="8" causality="output" variability="continuous" initial="calculated" description="header pressure"><Real unit="Pa"/></ScalarVariable>
    <ScalarVariable name="T" valueReference="9" causality="output" variability="continuous" initial="calculated" description="header temperature"><Real unit="K"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="9"/><Unknown index="10"/></Outputs>
    <Derivatives><Unknown index="2"/><Unknown index="4"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/><Unknown index="4"/><Unknown index="9"/><Unknown index="10"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
