/* The FMI co-simulation state machine (FMI 2.0 section 4.2.4; FMI 3.0 section 4.3 without
 * event mode).  Generated from models/maglev_fmi/states.py by
 * `python -m maglev_fmi.states > orchestrator/fmu_build/native/fmi_states.h`; do not edit (a test
 * compares this file with the table).  The operations:
 *   OP_SETUP: fmi2SetupExperiment
 *   OP_ENTER_INIT: fmi2EnterInitializationMode, fmi3EnterInitializationMode
 *   OP_EXIT_INIT: fmi2ExitInitializationMode, fmi3ExitInitializationMode
 *   OP_DO_STEP: fmi2DoStep, fmi3DoStep
 *   OP_TERMINATE: fmi2Terminate, fmi3Terminate
 *   OP_RESET: fmi2Reset, fmi3Reset
 *   OP_GET: fmi2GetReal, fmi2GetInteger, fmi2GetBoolean, fmi2GetString, fmi3GetFloat64, fmi3GetInt32, fmi3GetInt64, fmi3GetBoolean, fmi3GetString
 *   OP_SET: fmi2SetReal, fmi2SetInteger, fmi2SetBoolean, fmi2SetString, fmi3SetFloat64, fmi3SetInt32, fmi3SetInt64, fmi3SetBoolean, fmi3SetString
 *   OP_STATUS: fmi2GetStatus, fmi2GetRealStatus, fmi2GetIntegerStatus, fmi2GetBooleanStatus, fmi2GetStringStatus
 *   OP_FMU_STATE: fmi2GetFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate, fmi2SerializedFMUstateSize, fmi2SerializeFMUstate, fmi2DeSerializeFMUstate, fmi3GetFMUState, fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize, fmi3SerializeFMUState, fmi3DeserializeFMUState
 */
#ifndef MAGLEV_FMI_STATES_H
#define MAGLEV_FMI_STATES_H

enum {
    ST_INSTANTIATED,
    ST_INIT_MODE,
    ST_STEP_COMPLETE,
    ST_STEP_FAILED,
    ST_TERMINATED,
    ST_ERROR,
    N_STATES
};
static const char *const STATE_NAMES[2][N_STATES] = {
    {"Instantiated", "InitializationMode", "StepComplete", "StepFailed", "Terminated", "Error"},
    {"Instantiated", "InitializationMode", "StepMode", "StepMode after a discarded step", "Terminated", "Error"},
};
enum {
    OP_SETUP,
    OP_ENTER_INIT,
    OP_EXIT_INIT,
    OP_DO_STEP,
    OP_TERMINATE,
    OP_RESET,
    OP_GET,
    OP_SET,
    OP_STATUS,
    OP_FMU_STATE,
    N_OPERATIONS
};
#define OP(x) (1u << (x))
static const unsigned ALLOWED[N_STATES] = {
    [ST_INSTANTIATED] = OP(OP_SETUP) | OP(OP_ENTER_INIT) | OP(OP_RESET) | OP(OP_SET) | OP(OP_FMU_STATE),
    [ST_INIT_MODE] = OP(OP_EXIT_INIT) | OP(OP_RESET) | OP(OP_GET) | OP(OP_SET) | OP(OP_FMU_STATE),
    [ST_STEP_COMPLETE] = OP(OP_DO_STEP) | OP(OP_TERMINATE) | OP(OP_RESET) | OP(OP_GET) | OP(OP_SET) | OP(OP_STATUS) | OP(OP_FMU_STATE),
    [ST_STEP_FAILED] = OP(OP_TERMINATE) | OP(OP_RESET) | OP(OP_GET) | OP(OP_STATUS) | OP(OP_FMU_STATE),
    [ST_TERMINATED] = OP(OP_RESET) | OP(OP_GET) | OP(OP_STATUS) | OP(OP_FMU_STATE),
    [ST_ERROR] = OP(OP_RESET) | OP(OP_GET) | OP(OP_FMU_STATE),
};
static const int STATE_AFTER[N_OPERATIONS] = {
    [OP_SETUP] = -1,
    [OP_ENTER_INIT] = ST_INIT_MODE,
    [OP_EXIT_INIT] = ST_STEP_COMPLETE,
    [OP_DO_STEP] = ST_STEP_COMPLETE,
    [OP_TERMINATE] = ST_TERMINATED,
    [OP_RESET] = ST_INSTANTIATED,
    [OP_GET] = -1,
    [OP_SET] = -1,
    [OP_STATUS] = -1,
    [OP_FMU_STATE] = -1,
};

#endif
