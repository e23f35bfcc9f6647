/*
 * maglev_fmi2.h - the FMI 2.0 co-simulation types our native wrapper needs, and the function
 * table through which the loader (loader.c) forwards every fmi2 call to the bridge (bridge.c).
 *
 * The types are written from the FMI 2.0 standard (fmi2TypesPlatform.h / fmi2FunctionTypes.h:
 * the ABI every FMI 2.0 host uses on Linux x86-64); no header of another project is copied.
 *
 * Why two shared objects: the loader is what the host dlopen()s.  It must load in any host with
 * RTLD_NOW | RTLD_LOCAL, so it references no Python symbol at all.  The bridge is compiled
 * against Python.h and leaves the Python C-API symbols undefined, like a CPython extension
 * module; the loader dlopen()s it only after it has made a Python runtime's symbols global.
 */
#ifndef MAGLEV_FMI2_H
#define MAGLEV_FMI2_H

#include <stddef.h>

#include "maglev_fmi3.h"

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum {
    fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated
} fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* Bumped whenever the table below changes; loader and bridge of one FMU are always built
 * together, the check only catches a hand-assembled FMU. */
#define MAGLEV_BRIDGE_ABI 2

/* The FMI 3.0 value access of fmi3Get/Set<Type> (MaglevBridge.values3). */
typedef enum {
    V3_GET_FLOAT64, V3_SET_FLOAT64, V3_GET_INT32, V3_SET_INT32, V3_GET_INT64, V3_SET_INT64,
    V3_GET_BOOLEAN, V3_SET_BOOLEAN, V3_GET_STRING, V3_SET_STRING
} MaglevValues3;

/* The bridge's entry points, one per fmi2 function that takes an instance, in the order of the
 * standard's function list.  The loader calls instantiate only after it made Python global. */
typedef struct {
    int abi;
    size_t size;
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*free_instance)(fmi2Component);
    fmi2Status (*set_debug_logging)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
    fmi2Status (*setup_experiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                   fmi2Real);
    fmi2Status (*enter_initialization_mode)(fmi2Component);
    fmi2Status (*exit_initialization_mode)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*reset)(fmi2Component);
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*get_integer)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*get_boolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*get_string)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*set_integer)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2Integer[]);
    fmi2Status (*set_boolean)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2Boolean[]);
    fmi2Status (*set_string)(fmi2Component, const fmi2ValueReference[], size_t,
                             const fmi2String[]);
    fmi2Status (*get_fmu_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*set_fmu_state)(fmi2Component, fmi2FMUstate);
    fmi2Status (*free_fmu_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*serialized_fmu_state_size)(fmi2Component, fmi2FMUstate, size_t *);
    fmi2Status (*serialize_fmu_state)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
    fmi2Status (*deserialize_fmu_state)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*get_status)(fmi2Component, fmi2StatusKind, fmi2Status *);
    fmi2Status (*get_real_status)(fmi2Component, fmi2StatusKind, fmi2Real *);
    fmi2Status (*get_integer_status)(fmi2Component, fmi2StatusKind, fmi2Integer *);
    fmi2Status (*get_boolean_status)(fmi2Component, fmi2StatusKind, fmi2Boolean *);
    fmi2Status (*get_string_status)(fmi2Component, fmi2StatusKind, fmi2String *);
    /* every other fmi2 function of an instance (derivatives, cancelStep) is refused by the
     * bridge with this one, so that the message names the function */
    fmi2Status (*unsupported)(fmi2Component, const char *function);
    /* FMI 3.0 (loader.c compiled with MAGLEV_FMI3): the calls whose arguments differ from FMI
     * 2.0.  Every other fmi3 function of an instance is forwarded to its FMI 2.0 entry above
     * (same arguments; fmi3Status and fmi2Status agree on OK ... Fatal), so both versions run
     * through one state machine. */
    fmi2Component (*instantiate3)(fmi3String instanceName, fmi3String instantiationToken,
                                  fmi3String resourcePath, fmi3Boolean visible,
                                  fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                  fmi3Boolean earlyReturnAllowed,
                                  const fmi3ValueReference requiredIntermediateVariables[],
                                  size_t nRequiredIntermediateVariables,
                                  fmi3InstanceEnvironment instanceEnvironment,
                                  fmi3LogMessageCallback logMessage,
                                  fmi3IntermediateUpdateCallback intermediateUpdate);
    fmi2Status (*enter_initialization_mode3)(fmi2Component, fmi3Boolean toleranceDefined,
                                             fmi3Float64 tolerance, fmi3Float64 startTime,
                                             fmi3Boolean stopTimeDefined, fmi3Float64 stopTime);
    fmi2Status (*do_step3)(fmi2Component, fmi3Float64 currentCommunicationPoint,
                           fmi3Float64 communicationStepSize,
                           fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                           fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                           fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime);
    fmi2Status (*values3)(fmi2Component, MaglevValues3 access, const fmi3ValueReference vr[],
                          size_t nvr, void *values, size_t nValues);
} MaglevBridge;

/* The one symbol the bridge exports. */
typedef const MaglevBridge *(*MaglevBridgeEntry)(void);
#define MAGLEV_BRIDGE_ENTRY "maglev_bridge_table"

#endif
