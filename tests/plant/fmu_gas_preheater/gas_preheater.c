/* The gas preheater of examples/gas_preheater as an FMI 2.0 model-exchange FMU (built by the tests).
 *
 * States m (kg), T_gas (K); inputs m_out (kg/s), Q (W), m_in (kg/s), T_in (K); outputs P (Pa), T (K).
 *   dm/dt = m_in - m_out
 *   dT/dt = (m_in (c_p T_in - c_v T) - m_out R_s T + Q) / (m c_v),   P = m R_s T / V
 * The arithmetic is the Python model's, in the same order, on physical (unscaled) states.
 */
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

#define N_STATES 2
#define N_VARS 10
/* value references */
enum { VR_M, VR_T_GAS, VR_DER_M, VR_DER_T, VR_M_OUT, VR_Q, VR_M_IN, VR_T_IN, VR_P, VR_T };

static const double R_S = 8.314462618 / 0.016, V = 150.0, C_P = 2900.0;

typedef struct { double v[N_VARS]; double time; } Model;

static void evaluate(Model* s) {
  const double c_v = C_P - R_S;
  const double m = s->v[VR_M], T = s->v[VR_T_GAS];
  const double m_out = s->v[VR_M_OUT], Q = s->v[VR_Q], m_in = s->v[VR_M_IN], T_in = s->v[VR_T_IN];
  s->v[VR_DER_M] = m_in - m_out;
  s->v[VR_DER_T] = (m_in * (C_P * T_in - c_v * T) - m_out * R_S * T + Q) / (m * c_v);
  s->v[VR_P] = m * R_S * T / V;
  s->v[VR_T] = T;
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
  (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean logging) {
  Model* s;
  (void)name; (void)location; (void)cb; (void)visible; (void)logging;
  if (type != fmi2ModelExchange || strcmp(guid, "{8c4e810f-3df3-4a00-8276-176fa3c9f000}") != 0) return NULL;
#ifdef AUTOCTL_TEST_CRASH_AT_INSTANTIATE
  /* A broken binary, for the load-probe test: it kills whichever process loads it. */
  raise(SIGSEGV);
#endif
  s = (Model*)calloc(1, sizeof(Model));
  if (!s) return NULL;
  s->v[VR_M] = 503.62671570769004; s->v[VR_T_GAS] = 573.15;
  s->v[VR_M_OUT] = 100.0; s->v[VR_Q] = 81200000.0; s->v[VR_M_IN] = 100.0; s->v[VR_T_IN] = 293.15;
  evaluate(s);
  return s;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
  (void)tol_defined; (void)tol; (void)stop_defined; (void)stop; ((Model*)c)->time = start; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { evaluate((Model*)c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
  Model* s = (Model*)c; size_t i;
  evaluate(s);
  for (i = 0; i < n; ++i) { if (vr[i] >= N_VARS) return fmi2Error; value[i] = s->v[vr[i]]; }
  return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
  Model* s = (Model*)c; size_t i;
  for (i = 0; i < n; ++i) { if (vr[i] >= N_VARS) return fmi2Error; s->v[vr[i]] = value[i]; }
  return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
  (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
  (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
  (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
  (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
  (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
  (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t* n) {
  (void)c; (void)st; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
  (void)c; (void)st; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* st) {
  (void)c; (void)b; (void)n; (void)st; return fmi2Error;
}
/* Forward mode of evaluate(): the tangents dz of the unknowns z (derivatives, outputs) for the seeds
 * dv of the knowns u (states, inputs); FMI 2.0 passes the unknowns first. The modelDescription
 * declares providesDirectionalDerivative when the test builds the variant with exact derivatives. */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference z[], size_t nz,
                                        const fmi2ValueReference u[], size_t nu, const fmi2Real dv[], fmi2Real dz[]) {
  Model* s = (Model*)c;
  double d[N_VARS] = {0.0};
  size_t i;
  for (i = 0; i < nu; i++) {
    if (u[i] >= N_VARS) return fmi2Error;
    d[u[i]] = dv[i];
  }
  evaluate(s);
  {
    const double c_v = C_P - R_S;
    const double m = s->v[VR_M], T = s->v[VR_T_GAS];
    const double m_out = s->v[VR_M_OUT], Q = s->v[VR_Q], m_in = s->v[VR_M_IN], T_in = s->v[VR_T_IN];
    const double den = m * c_v;
    const double dnum = d[VR_M_IN] * (C_P * T_in - c_v * T) + m_in * (C_P * d[VR_T_IN] - c_v * d[VR_T_GAS])
                        - d[VR_M_OUT] * R_S * T - m_out * R_S * d[VR_T_GAS] + d[VR_Q];
    d[VR_DER_M] = d[VR_M_IN] - d[VR_M_OUT];
    d[VR_DER_T] = dnum / den - s->v[VR_DER_T] * (d[VR_M] * c_v) / den;
    d[VR_P] = (d[VR_M] * T + m * d[VR_T_GAS]) * R_S / V;
    d[VR_T] = d[VR_T_GAS];
    (void)Q;
  }
  for (i = 0; i < nz; i++) {
    if (z[i] >= N_VARS) return fmi2Error;
    dz[i] = d[z[i]];
  }
  return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
  (void)c;
  info->newDiscreteStatesNeeded = fmi2False; info->terminateSimulation = fmi2False;
  info->nominalsOfContinuousStatesChanged = fmi2False; info->valuesOfContinuousStatesChanged = fmi2False;
  info->nextEventTimeDefined = fmi2False; info->nextEventTime = 0.0;
  return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set, fmi2Boolean* enter, fmi2Boolean* stop) {
  (void)c; (void)no_set; *enter = fmi2False; *stop = fmi2False; return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model*)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
  Model* s = (Model*)c;
  if (n != N_STATES) return fmi2Error;
  s->v[VR_M] = x[0]; s->v[VR_T_GAS] = x[1];
  return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
  Model* s = (Model*)c;
  if (n != N_STATES) return fmi2Error;
  evaluate(s);
  dx[0] = s->v[VR_DER_M]; dx[1] = s->v[VR_DER_T];
  return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) { (void)c; (void)e; return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
  Model* s = (Model*)c;
  if (n != N_STATES) return fmi2Error;
  x[0] = s->v[VR_M]; x[1] = s->v[VR_T_GAS];
  return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
  (void)c;
  if (n != N_STATES) return fmi2Error;
  x[0] = 503.6267; x[1] = 573.15;
  return fmi2OK;
}
