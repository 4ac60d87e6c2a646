/*
 * fmi3_native.c -- the FMI 3.0 Co-Simulation API of golfrig's native FMUs
 * (GolfrigPlantNative3, GolfrigControllerNative3): a wrapper over the FMI 2.0 layer.
 *
 * One copy of everything: this translation unit includes golfrig_native.c (the FMI 2.0 CS
 * layer of the native FMUs: state machine, checks, messages, the model's step logic) and
 * so the same generated equations (golfrig_gen.c, from fmu_src by native/codegen.py).  Each
 * fmi3* function maps onto the fmi2* function(s) of the same meaning:
 *
 *   fmi3InstantiateCoSimulation  fmi2Instantiate (instantiationToken = the GUID it checks),
 *                                the FMI 3.0 logger behind an FMI 2.0 logger trampoline
 *   fmi3EnterInitializationMode  fmi2SetupExperiment + fmi2EnterInitializationMode
 *   fmi3DoStep                   fmi2DoStep; no event, no early return, lastSuccessfulTime
 *                                = the end of the step (its start if the step failed)
 *   fmi3Get/SetFloat64, Int32, Boolean   fmi2Get/SetReal, Integer, Boolean (value
 *                                references are the FMI 2.0 FMU's: unique across types);
 *                                the independent variable `time` (GR3_TIME_VR) reads the
 *                                FMU's current time
 *   FMU state get/set/free/serialize      the FMI 2.0 ones (the same checked format)
 *
 * Messages name the FMI 2.0 function that refused the call (e.g. "fmi2DoStep: ...").
 * Everything FMI 3.0 adds that these FMUs do not have (event mode, clocks, intervals,
 * other numeric types, binaries, strings, derivatives, model exchange, scheduled
 * execution) answers fmi3Error with a message, or fmi3OK for an empty request of a type
 * with no variables.  The build links with a version script that exports the fmi3*
 * functions only (native/fmi3_fmu.py), so the fmi2* functions stay internal.
 */
#include "fmi3_types.h"
#include "golfrig_native.c"

#define GR3_MAX_VALUES 256 /* values per Boolean call (converted on the stack) */

/* One FMI 3.0 instance: the FMI 2.0 instance and the host's FMI 3.0 callbacks. */
typedef struct {
    gr_inst *g;
    fmi2CallbackFunctions cb; /* what the FMI 2.0 layer logs through (env = this) */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} gr3_inst;

/* The FMI 2.0 logger of every instance: formats the message, forwards it to FMI 3.0's. */
static void gr3_logger(fmi2ComponentEnvironment env, fmi2String instanceName,
                       fmi2Status status, fmi2String category, fmi2String message, ...) {
    gr3_inst *w = env;
    char buf[2 * GR_MSG];
    va_list ap;
    (void)instanceName;
    if (w == NULL || w->log == NULL || message == NULL) return;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    w->log(w->env, (fmi3Status)status, category, buf);
}

static gr_inst *gr3_g(fmi3Instance instance) {
    return instance ? ((gr3_inst *)instance)->g : NULL;
}

static fmi3Status gr3_error(fmi3Instance instance, const char *fmt, ...) GR_PRINTF(2, 3);
static fmi3Status gr3_error(fmi3Instance instance, const char *fmt, ...) {
    gr3_inst *w = instance;
    va_list ap;
    va_start(ap, fmt);
    gr_emit(w ? &w->cb : NULL, w && w->g ? w->g->name : NULL, fmi2Error, "logStatusError",
            fmt, ap);
    va_end(ap);
    return fmi3Error;
}

static fmi3Status gr3_unsupported(fmi3Instance instance, const char *fn) {
    return gr3_error(instance, "%s: not supported by %s (an FMI 3.0 co-simulation FMU with "
                     "no event mode, clocks or derivatives)", fn, GR_MODEL_IDENTIFIER);
}

static fmi3Status gr3_counts(fmi3Instance instance, const char *fn, size_t nvr, size_t nv) {
    if (nvr == nv) return fmi3OK;
    return gr3_error(instance, "%s: nValues = %lu, but %lu value references (all variables "
                     "of this FMU are scalars)", fn, (unsigned long)nv, (unsigned long)nvr);
}

/* ---------------------------------------------------------------- common functions */

GR_EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

GR_EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                         size_t nCategories, const fmi3String categories[]) {
    return (fmi3Status)fmi2SetDebugLogging(gr3_g(instance), loggingOn ? fmi2True : fmi2False,
                                           nCategories, categories);
}

GR_EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    gr3_inst *w = calloc(1, sizeof *w);
    if (w == NULL) return NULL;
    w->env = instanceEnvironment;
    w->log = logMessage;
    w->cb.logger = gr3_logger;
    w->cb.allocateMemory = calloc;
    w->cb.freeMemory = free;
    w->cb.componentEnvironment = w;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        gr_cb_error(&w->cb, instanceName, "fmi3InstantiateCoSimulation: %s has no event mode "
                    "and no intermediate variables (hasEventMode = false, "
                    "providesIntermediateUpdate = false)", GR_MODEL_IDENTIFIER);
        free(w);
        return NULL;
    }
    w->g = fmi2Instantiate(instanceName, fmi2CoSimulation, instantiationToken, resourcePath,
                           &w->cb, visible ? fmi2True : fmi2False,
                           loggingOn ? fmi2True : fmi2False);
    if (w->g == NULL) {
        free(w);
        return NULL;
    }
    return w;
}

GR_EXPORT fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn;
    if (logMessage != NULL)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: " GR_MODEL_IDENTIFIER " is a co-simulation "
                   "FMU only");
    return NULL;
}

GR_EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage != NULL)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " GR_MODEL_IDENTIFIER " is a "
                   "co-simulation FMU only");
    return NULL;
}

GR_EXPORT void fmi3FreeInstance(fmi3Instance instance) {
    gr3_inst *w = instance;
    if (w == NULL) return;
    fmi2FreeInstance(w->g);
    free(w);
}

GR_EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
                                                 fmi3Boolean toleranceDefined,
                                                 fmi3Float64 tolerance, fmi3Float64 startTime,
                                                 fmi3Boolean stopTimeDefined,
                                                 fmi3Float64 stopTime) {
    gr_inst *g = gr3_g(instance);
    fmi2Status s = fmi2SetupExperiment(g, toleranceDefined ? fmi2True : fmi2False, tolerance,
                                       startTime, stopTimeDefined ? fmi2True : fmi2False,
                                       stopTime);
    if (s > fmi2Warning) return (fmi3Status)s;
    return (fmi3Status)fmi2EnterInitializationMode(g);
}

GR_EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return (fmi3Status)fmi2ExitInitializationMode(gr3_g(instance));
}

GR_EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return gr3_unsupported(instance, "fmi3EnterEventMode");
}

GR_EXPORT fmi3Status fmi3Terminate(fmi3Instance instance) {
    return (fmi3Status)fmi2Terminate(gr3_g(instance));
}

GR_EXPORT fmi3Status fmi3Reset(fmi3Instance instance) {
    return (fmi3Status)fmi2Reset(gr3_g(instance));
}

/* ---------------------------------------------------------------- get, set */

GR_EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, fmi3Float64 values[], size_t nValues) {
    gr_inst *g = gr3_g(instance);
    if (gr3_counts(instance, "fmi3GetFloat64", nvr, nValues) != fmi3OK) return fmi3Error;
    size_t i = 0;
    while (i < nvr && vr[i] != GR3_TIME_VR) i++;
    if (i == nvr) return (fmi3Status)fmi2GetReal(g, vr, nvr, values);
    /* the independent variable is in the request: read the others around it */
    fmi2Status worst = fmi2OK;
    for (i = 0; i < nvr; i++) {
        fmi2Status s;
        if (vr[i] == GR3_TIME_VR) {
            if (g == NULL) return gr3_error(instance, "fmi3GetFloat64 called with a NULL "
                                            "instance");
            values[i] = g->time_known ? g->t_expected : 0.0;
            continue;
        }
        s = fmi2GetReal(g, &vr[i], 1, &values[i]);
        if (s > fmi2Warning) return (fmi3Status)s;
        if (s > worst) worst = s;
    }
    return (fmi3Status)worst;
}

GR_EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Float64 values[], size_t nValues) {
    if (gr3_counts(instance, "fmi3SetFloat64", nvr, nValues) != fmi3OK) return fmi3Error;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] == GR3_TIME_VR)
            return gr3_error(instance, "fmi3SetFloat64: value reference %u is the independent "
                             "variable time: it cannot be set", (unsigned)vr[i]);
    return (fmi3Status)fmi2SetReal(gr3_g(instance), vr, nvr, values);
}

/* fmi3Int32 is int32_t, fmi2Integer int: the same type on every platform golfrig builds for */
typedef char gr3_int32_is_int[sizeof(fmi3Int32) == sizeof(fmi2Integer) ? 1 : -1];

GR_EXPORT fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Int32 values[], size_t nValues) {
    if (gr3_counts(instance, "fmi3GetInt32", nvr, nValues) != fmi3OK) return fmi3Error;
    return (fmi3Status)fmi2GetInteger(gr3_g(instance), vr, nvr, (fmi2Integer *)values);
}

GR_EXPORT fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Int32 values[], size_t nValues) {
    if (gr3_counts(instance, "fmi3SetInt32", nvr, nValues) != fmi3OK) return fmi3Error;
    return (fmi3Status)fmi2SetInteger(gr3_g(instance), vr, nvr, (const fmi2Integer *)values);
}

GR_EXPORT fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, fmi3Boolean values[], size_t nValues) {
    fmi2Boolean tmp[GR3_MAX_VALUES];
    if (gr3_counts(instance, "fmi3GetBoolean", nvr, nValues) != fmi3OK) return fmi3Error;
    if (nvr > GR3_MAX_VALUES)
        return gr3_error(instance, "fmi3GetBoolean: %lu values, at most %d per call",
                         (unsigned long)nvr, GR3_MAX_VALUES);
    fmi2Status s = fmi2GetBoolean(gr3_g(instance), vr, nvr, tmp);
    if (s <= fmi2Warning)
        for (size_t i = 0; i < nvr; i++) values[i] = tmp[i] != fmi2False;
    return (fmi3Status)s;
}

GR_EXPORT fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Boolean values[], size_t nValues) {
    fmi2Boolean tmp[GR3_MAX_VALUES];
    if (gr3_counts(instance, "fmi3SetBoolean", nvr, nValues) != fmi3OK) return fmi3Error;
    if (nvr > GR3_MAX_VALUES)
        return gr3_error(instance, "fmi3SetBoolean: %lu values, at most %d per call",
                         (unsigned long)nvr, GR3_MAX_VALUES);
    for (size_t i = 0; i < nvr; i++) tmp[i] = values[i] ? fmi2True : fmi2False;
    return (fmi3Status)fmi2SetBoolean(gr3_g(instance), vr, nvr, tmp);
}

/* A type these FMUs have no variable of: an empty request is OK, any value reference is
   unknown (the message names the first). */
static fmi3Status gr3_no_type(fmi3Instance instance, const char *fn,
                              const fmi3ValueReference vr[], size_t nvr) {
    if (nvr == 0) return fmi3OK;
    return gr3_error(instance, "%s: unknown value reference %u (%s has no variable of this "
                     "type)", fn, (unsigned)vr[0], GR_MODEL_IDENTIFIER);
}

#define GR3_NO_GET(NAME, T)                                                                 \
    GR_EXPORT fmi3Status fmi3Get##NAME(fmi3Instance instance, const fmi3ValueReference vr[], \
                                       size_t nvr, T values[], size_t nValues) {             \
        (void)values, (void)nValues;                                                         \
        return gr3_no_type(instance, "fmi3Get" #NAME, vr, nvr);                              \
    }
#define GR3_NO_SET(NAME, T)                                                                 \
    GR_EXPORT fmi3Status fmi3Set##NAME(fmi3Instance instance, const fmi3ValueReference vr[], \
                                       size_t nvr, const T values[], size_t nValues) {       \
        (void)values, (void)nValues;                                                         \
        return gr3_no_type(instance, "fmi3Set" #NAME, vr, nvr);                              \
    }
#define GR3_NO_TYPE(NAME, T) GR3_NO_GET(NAME, T) GR3_NO_SET(NAME, T)

GR3_NO_TYPE(Float32, fmi3Float32)
GR3_NO_TYPE(Int8, fmi3Int8)
GR3_NO_TYPE(UInt8, fmi3UInt8)
GR3_NO_TYPE(Int16, fmi3Int16)
GR3_NO_TYPE(UInt16, fmi3UInt16)
GR3_NO_TYPE(UInt32, fmi3UInt32)
GR3_NO_TYPE(Int64, fmi3Int64)
GR3_NO_TYPE(UInt64, fmi3UInt64)
GR3_NO_TYPE(String, fmi3String)

GR_EXPORT fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, size_t valueSizes[], fmi3Binary values[],
                                   size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    return gr3_no_type(instance, "fmi3GetBinary", vr, nvr);
}

GR_EXPORT fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const size_t valueSizes[],
                                   const fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    return gr3_no_type(instance, "fmi3SetBinary", vr, nvr);
}

GR_EXPORT fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Clock values[]) {
    (void)values;
    return gr3_no_type(instance, "fmi3GetClock", vr, nvr);
}

GR_EXPORT fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Clock values[]) {
    (void)values;
    return gr3_no_type(instance, "fmi3SetClock", vr, nvr);
}

/* ---------------------------------------------------------------- co-simulation */

GR_EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return gr3_unsupported(instance, "fmi3EnterStepMode (there is no event mode to leave)");
}

GR_EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                fmi3Float64 communicationStepSize,
                                fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                fmi3Boolean *eventHandlingNeeded,
                                fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                fmi3Float64 *lastSuccessfulTime) {
    gr_inst *g = gr3_g(instance);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = currentCommunicationPoint;
    fmi2Status s = fmi2DoStep(g, currentCommunicationPoint, communicationStepSize,
                              noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    if (s <= fmi2Warning && lastSuccessfulTime) *lastSuccessfulTime = g->t_expected;
    return (fmi3Status)s;
}

GR_EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                              const fmi3ValueReference vr[], size_t nvr,
                                              const fmi3Int32 orders[], fmi3Float64 values[],
                                              size_t nValues) {
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    return gr3_unsupported(instance, "fmi3GetOutputDerivatives");
}

/* ---------------------------------------------------------------- FMU state */

GR_EXPORT fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)fmi2GetFMUstate(gr3_g(instance), FMUState);
}

GR_EXPORT fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return (fmi3Status)fmi2SetFMUstate(gr3_g(instance), FMUState);
}

GR_EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)fmi2FreeFMUstate(gr3_g(instance), FMUState);
}

GR_EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                                size_t *size) {
    return (fmi3Status)fmi2SerializedFMUstateSize(gr3_g(instance), FMUState, size);
}

GR_EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                           fmi3Byte serializedState[], size_t size) {
    return (fmi3Status)fmi2SerializeFMUstate(gr3_g(instance), FMUState,
                                             (fmi2Byte *)serializedState, size);
}

GR_EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance instance,
                                             const fmi3Byte serializedState[], size_t size,
                                             fmi3FMUState *FMUState) {
    return (fmi3Status)fmi2DeSerializeFMUstate(gr3_g(instance),
                                               (const fmi2Byte *)serializedState, size,
                                               FMUState);
}

/* ---------------------------------------------------------------- not provided */

GR_EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                                         fmi3ValueReference valueReference,
                                                         size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    return gr3_unsupported(instance, "fmi3GetNumberOfVariableDependencies (the dependencies "
                           "are in modelDescription.xml's ModelStructure)");
}

GR_EXPORT fmi3Status fmi3GetVariableDependencies(fmi3Instance instance,
                                                 fmi3ValueReference dependent,
                                                 size_t elementIndicesOfDependent[],
                                                 fmi3ValueReference independents[],
                                                 size_t elementIndicesOfIndependents[],
                                                 fmi3DependencyKind dependencyKinds[],
                                                 size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents;
    (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies;
    return gr3_unsupported(instance, "fmi3GetVariableDependencies (the dependencies are in "
                           "modelDescription.xml's ModelStructure)");
}

#define GR3_DERIVATIVE(NAME)                                                                 \
    GR_EXPORT fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference unknowns[],    \
                              size_t nUnknowns, const fmi3ValueReference knowns[],           \
                              size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,        \
                              fmi3Float64 sensitivity[], size_t nSensitivity) {              \
        (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed;            \
        (void)nSeed, (void)sensitivity, (void)nSensitivity;                                  \
        return gr3_unsupported(instance, #NAME);                                             \
    }
GR3_DERIVATIVE(fmi3GetDirectionalDerivative)
GR3_DERIVATIVE(fmi3GetAdjointDerivative)

#define GR3_NO_ARGS(NAME)                                                                    \
    GR_EXPORT fmi3Status NAME(fmi3Instance instance) { return gr3_unsupported(instance, #NAME); }
GR3_NO_ARGS(fmi3EnterConfigurationMode)
GR3_NO_ARGS(fmi3ExitConfigurationMode)
GR3_NO_ARGS(fmi3EvaluateDiscreteStates)
GR3_NO_ARGS(fmi3EnterContinuousTimeMode)

GR_EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                            const fmi3ValueReference vr[], size_t nvr,
                                            fmi3Float64 intervals[],
                                            fmi3IntervalQualifier qualifiers[]) {
    (void)intervals, (void)qualifiers;
    return gr3_no_type(instance, "fmi3GetIntervalDecimal", vr, nvr);
}

GR_EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                             const fmi3ValueReference vr[], size_t nvr,
                                             fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                             fmi3IntervalQualifier qualifiers[]) {
    (void)counters, (void)resolutions, (void)qualifiers;
    return gr3_no_type(instance, "fmi3GetIntervalFraction", vr, nvr);
}

GR_EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                         size_t nvr, fmi3Float64 shifts[]) {
    (void)shifts;
    return gr3_no_type(instance, "fmi3GetShiftDecimal", vr, nvr);
}

GR_EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                          size_t nvr, fmi3UInt64 counters[],
                                          fmi3UInt64 resolutions[]) {
    (void)counters, (void)resolutions;
    return gr3_no_type(instance, "fmi3GetShiftFraction", vr, nvr);
}

GR_EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                            const fmi3ValueReference vr[], size_t nvr,
                                            const fmi3Float64 intervals[]) {
    (void)intervals;
    return gr3_no_type(instance, "fmi3SetIntervalDecimal", vr, nvr);
}

GR_EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                             const fmi3ValueReference vr[], size_t nvr,
                                             const fmi3UInt64 counters[],
                                             const fmi3UInt64 resolutions[]) {
    (void)counters, (void)resolutions;
    return gr3_no_type(instance, "fmi3SetIntervalFraction", vr, nvr);
}

GR_EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                         size_t nvr, const fmi3Float64 shifts[]) {
    (void)shifts;
    return gr3_no_type(instance, "fmi3SetShiftDecimal", vr, nvr);
}

GR_EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                          size_t nvr, const fmi3UInt64 counters[],
                                          const fmi3UInt64 resolutions[]) {
    (void)counters, (void)resolutions;
    return gr3_no_type(instance, "fmi3SetShiftFraction", vr, nvr);
}

GR_EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                              fmi3Boolean *discreteStatesNeedUpdate,
                                              fmi3Boolean *terminateSimulation,
                                              fmi3Boolean *nominalsOfContinuousStatesChanged,
                                              fmi3Boolean *valuesOfContinuousStatesChanged,
                                              fmi3Boolean *nextEventTimeDefined,
                                              fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate, (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged, (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined, (void)nextEventTime;
    return gr3_unsupported(instance, "fmi3UpdateDiscreteStates");
}

/* ---------------------------------------------------------------- model exchange only */

GR_EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                                 fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                 fmi3Boolean *enterEventMode,
                                                 fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return gr3_unsupported(instance, "fmi3CompletedIntegratorStep");
}

GR_EXPORT fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return gr3_unsupported(instance, "fmi3SetTime");
}

#define GR3_STATES(NAME, T)                                                                  \
    GR_EXPORT fmi3Status NAME(fmi3Instance instance, T values[], size_t n) {                 \
        (void)values, (void)n;                                                               \
        return gr3_unsupported(instance, #NAME);                                             \
    }
GR3_STATES(fmi3SetContinuousStates, const fmi3Float64)
GR3_STATES(fmi3GetContinuousStateDerivatives, fmi3Float64)
GR3_STATES(fmi3GetEventIndicators, fmi3Float64)
GR3_STATES(fmi3GetContinuousStates, fmi3Float64)
GR3_STATES(fmi3GetNominalsOfContinuousStates, fmi3Float64)

GR_EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                                    size_t *nEventIndicators) {
    (void)nEventIndicators;
    return gr3_unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

GR_EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                                     size_t *nContinuousStates) {
    (void)nContinuousStates;
    return gr3_unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

/* ---------------------------------------------------------------- scheduled execution */

GR_EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance instance,
                                                fmi3ValueReference clockReference,
                                                fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    return gr3_unsupported(instance, "fmi3ActivateModelPartition");
}
