/*
 * loader_fmi3.c - the FMI 3.0 co-simulation interface of loader.c (included by it when
 * compiled with MAGLEV_FMI3; the FMU is then an FMI 3.0 FMU, binaries/x86_64-linux/).
 *
 * Every function of the FMI 3.0 standard is exported, so that importers that resolve all of
 * them when they load the binary (fmusim) can load it.  The co-simulation calls of an FMU
 * without event mode, clocks or arrays are forwarded to the bridge: those with FMI 2.0's
 * arguments to the FMI 2.0 entry of its table, the others to its FMI 3.0 entries (see
 * maglev_fmi2.h); so one state machine and one set of Python calls serve both versions.
 * Every other function returns fmi3Error with a log line naming it.
 */

#define CALL3(call) \
    do { if (instance == NULL || g_bridge == NULL) return fmi3Error; \
         return (fmi3Status)g_bridge->call; } while (0)
#define UNSUPPORTED3(name) CALL3(unsupported(instance, name))
/* A function this FMU does not support, with the standard's parameters after the instance
 * (unused: -Wunused-parameter is off in this file). */
#define REFUSE3(name, why, ...) \
    EXPORT fmi3Status name(fmi3Instance instance, __VA_ARGS__) { UNSUPPORTED3(#name why); }
#define REFUSE3_NO_ARGS(name, why) \
    EXPORT fmi3Status name(fmi3Instance instance) { UNSUPPORTED3(#name why); }
#pragma GCC diagnostic ignored "-Wunused-parameter"

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                      size_t nCategories, const fmi3String categories[]) {
    CALL3(set_debug_logging(instance, loggingOn ? fmi2True : fmi2False, nCategories, categories));
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    HostLogger log = {NULL, logMessage, instanceEnvironment, instanceName};
    const MaglevBridge *bridge = the_bridge(&log, "fmi3InstantiateCoSimulation");
    return bridge ? bridge->instantiate3(instanceName, instantiationToken, resourcePath, visible,
                                         loggingOn, eventModeUsed, earlyReturnAllowed,
                                         requiredIntermediateVariables,
                                         nRequiredIntermediateVariables, instanceEnvironment,
                                         logMessage, intermediateUpdate)
                  : NULL;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage) {
    HostLogger log = {NULL, logMessage, instanceEnvironment, instanceName};
    host_log(&log, fmi2Error, "fmi3InstantiateModelExchange: the FMU %s supports co-simulation "
             "only (fmi3InstantiateCoSimulation)", MAGLEV_MODEL_IDENTIFIER);
    return NULL;
}

EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    HostLogger log = {NULL, logMessage, instanceEnvironment, instanceName};
    host_log(&log, fmi2Error, "fmi3InstantiateScheduledExecution: the FMU %s supports "
             "co-simulation only (fmi3InstantiateCoSimulation)", MAGLEV_MODEL_IDENTIFIER);
    return NULL;
}

EXPORT void fmi3FreeInstance(fmi3Instance instance) {
    if (instance != NULL && g_bridge != NULL) g_bridge->free_instance(instance);
}

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                              fmi3Float64 tolerance, fmi3Float64 startTime,
                                              fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    CALL3(enter_initialization_mode3(instance, toleranceDefined, tolerance, startTime,
                                     stopTimeDefined, stopTime));
}
EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CALL3(exit_initialization_mode(instance));
}
REFUSE3_NO_ARGS(fmi3EnterEventMode, " (the FMU has no Event Mode)")
EXPORT fmi3Status fmi3Terminate(fmi3Instance instance) { CALL3(terminate(instance)); }
EXPORT fmi3Status fmi3Reset(fmi3Instance instance) { CALL3(reset(instance)); }

/* ---- values: Float64, Int32, Int64 (Enumerations), Boolean, String */
#define VALUES3(name, ctype, access, cvalues)                                                  \
    EXPORT fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[],   \
                           size_t nValueReferences, cvalues ctype values[], size_t nValues) {  \
        CALL3(values3(instance, access, valueReferences, nValueReferences, (void *)values,      \
                      nValues));                                                              \
    }
VALUES3(fmi3GetFloat64, fmi3Float64, V3_GET_FLOAT64, )
VALUES3(fmi3SetFloat64, fmi3Float64, V3_SET_FLOAT64, const)
VALUES3(fmi3GetInt32, fmi3Int32, V3_GET_INT32, )
VALUES3(fmi3SetInt32, fmi3Int32, V3_SET_INT32, const)
VALUES3(fmi3GetInt64, fmi3Int64, V3_GET_INT64, )
VALUES3(fmi3SetInt64, fmi3Int64, V3_SET_INT64, const)
VALUES3(fmi3GetBoolean, fmi3Boolean, V3_GET_BOOLEAN, )
VALUES3(fmi3SetBoolean, fmi3Boolean, V3_SET_BOOLEAN, const)
VALUES3(fmi3GetString, fmi3String, V3_GET_STRING, )
VALUES3(fmi3SetString, fmi3String, V3_SET_STRING, const)

/* the types this FMU has no variables of */
#define NO_VALUES3(name, ctype, cvalues)                                                       \
    REFUSE3(name, " (the FMU has no variable of this type)",                                   \
            const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
            cvalues ctype values[], size_t nValues)
NO_VALUES3(fmi3GetFloat32, fmi3Float32, )
NO_VALUES3(fmi3SetFloat32, fmi3Float32, const)
NO_VALUES3(fmi3GetInt8, fmi3Int8, )
NO_VALUES3(fmi3SetInt8, fmi3Int8, const)
NO_VALUES3(fmi3GetUInt8, fmi3UInt8, )
NO_VALUES3(fmi3SetUInt8, fmi3UInt8, const)
NO_VALUES3(fmi3GetInt16, fmi3Int16, )
NO_VALUES3(fmi3SetInt16, fmi3Int16, const)
NO_VALUES3(fmi3GetUInt16, fmi3UInt16, )
NO_VALUES3(fmi3SetUInt16, fmi3UInt16, const)
NO_VALUES3(fmi3GetUInt32, fmi3UInt32, )
NO_VALUES3(fmi3SetUInt32, fmi3UInt32, const)
NO_VALUES3(fmi3GetUInt64, fmi3UInt64, )
NO_VALUES3(fmi3SetUInt64, fmi3UInt64, const)

REFUSE3(fmi3GetBinary, " (the FMU has no variable of this type)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[],
        fmi3Binary values[], size_t nValues)
REFUSE3(fmi3SetBinary, " (the FMU has no variable of this type)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
REFUSE3(fmi3GetClock, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[])
REFUSE3(fmi3SetClock, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3Clock values[])

/* ---- dependencies: in modelDescription.xml (<ModelStructure>), not at run time */
REFUSE3(fmi3GetNumberOfVariableDependencies, " (see <ModelStructure> in modelDescription.xml)",
        fmi3ValueReference valueReference, size_t *nDependencies)
REFUSE3(fmi3GetVariableDependencies, " (see <ModelStructure> in modelDescription.xml)",
        fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
        fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
        fmi3DependencyKind dependencyKinds[], size_t nDependencies)

/* ---- FMU state: the FMI 2.0 functions' arguments */
EXPORT fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CALL3(get_fmu_state(instance, FMUState));
}
EXPORT fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    CALL3(set_fmu_state(instance, FMUState));
}
EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CALL3(free_fmu_state(instance, FMUState));
}
EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                             size_t *size) {
    CALL3(serialized_fmu_state_size(instance, FMUState, size));
}
EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                        fmi3Byte serializedState[], size_t size) {
    CALL3(serialize_fmu_state(instance, FMUState, (fmi2Byte *)serializedState, size));
}
EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                          size_t size, fmi3FMUState *FMUState) {
    CALL3(deserialize_fmu_state(instance, (const fmi2Byte *)serializedState, size, FMUState));
}

/* ---- derivatives */
REFUSE3(fmi3GetDirectionalDerivative, "",
        const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[],
        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
        size_t nSensitivity)
REFUSE3(fmi3GetAdjointDerivative, "",
        const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[],
        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
        size_t nSensitivity)

/* ---- configuration mode, clocks, discrete states */
REFUSE3_NO_ARGS(fmi3EnterConfigurationMode, " (the FMU has no structural parameters)")
REFUSE3_NO_ARGS(fmi3ExitConfigurationMode, " (the FMU has no structural parameters)")
REFUSE3(fmi3GetIntervalDecimal, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
REFUSE3(fmi3GetIntervalFraction, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[],
        fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
REFUSE3(fmi3GetShiftDecimal, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[])
REFUSE3(fmi3GetShiftFraction, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[],
        fmi3UInt64 resolutions[])
REFUSE3(fmi3SetIntervalDecimal, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3Float64 intervals[])
REFUSE3(fmi3SetIntervalFraction, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
REFUSE3(fmi3SetShiftDecimal, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3Float64 shifts[])
REFUSE3(fmi3SetShiftFraction, " (the FMU has no clocks)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
REFUSE3_NO_ARGS(fmi3EvaluateDiscreteStates, " (the FMU has no Event Mode)")
REFUSE3(fmi3UpdateDiscreteStates, " (the FMU has no Event Mode)",
        fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,
        fmi3Boolean *nominalsOfContinuousStatesChanged,
        fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
        fmi3Float64 *nextEventTime)

/* ---- Model Exchange (the FMU is co-simulation only) */
REFUSE3_NO_ARGS(fmi3EnterContinuousTimeMode, " (co-simulation FMU)")
REFUSE3(fmi3CompletedIntegratorStep, " (co-simulation FMU)",
        fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *enterEventMode,
        fmi3Boolean *terminateSimulation)
REFUSE3(fmi3SetTime, " (co-simulation FMU)",
        fmi3Float64 time)
REFUSE3(fmi3SetContinuousStates, " (co-simulation FMU)",
        const fmi3Float64 continuousStates[], size_t nContinuousStates)
REFUSE3(fmi3GetContinuousStateDerivatives, " (co-simulation FMU)",
        fmi3Float64 derivatives[], size_t nContinuousStates)
REFUSE3(fmi3GetEventIndicators, " (co-simulation FMU)",
        fmi3Float64 eventIndicators[], size_t nEventIndicators)
REFUSE3(fmi3GetContinuousStates, " (co-simulation FMU)",
        fmi3Float64 continuousStates[], size_t nContinuousStates)
REFUSE3(fmi3GetNominalsOfContinuousStates, " (co-simulation FMU)",
        fmi3Float64 nominals[], size_t nContinuousStates)
REFUSE3(fmi3GetNumberOfEventIndicators, " (co-simulation FMU)",
        size_t *nEventIndicators)
REFUSE3(fmi3GetNumberOfContinuousStates, " (co-simulation FMU)",
        size_t *nContinuousStates)

/* ---- co-simulation */
REFUSE3_NO_ARGS(fmi3EnterStepMode, " (the FMU has no Event Mode; it is in Step Mode after "
                 "fmi3ExitInitializationMode)")
REFUSE3(fmi3GetOutputDerivatives, " (maxOutputDerivativeOrder is 0)",
        const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                             fmi3Float64 communicationStepSize,
                             fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    CALL3(do_step3(instance, currentCommunicationPoint, communicationStepSize,
                   noSetFMUStatePriorToCurrentPoint, eventHandlingNeeded, terminateSimulation,
                   earlyReturn, lastSuccessfulTime));
}

/* ---- scheduled execution */
REFUSE3(fmi3ActivateModelPartition, " (co-simulation FMU)",
        fmi3ValueReference clockReference, fmi3Float64 activationTime)
