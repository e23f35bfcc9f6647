/*
 * maglev_fmi3.h - the FMI 3.0 types our native wrapper needs (co-simulation, no arrays, no
 * clocks, no event mode).
 *
 * Written from the FMI 3.0 standard (fmi3PlatformTypes.h / fmi3FunctionTypes.h: the ABI every
 * FMI 3.0 importer uses on x86_64-linux); no header of another project is copied.  Only what
 * loader.c and bridge.c use is declared; the functions the FMU does not support are exported
 * by loader.c with the standard's parameter types written out.
 *
 * Differences from FMI 2.0 that matter here: fmi3Boolean is C's bool (one byte, not an int);
 * value references are uint32_t; Enumeration variables are read and written as fmi3Int64;
 * the log callback has no instance name and no variadic arguments (the message is plain
 * text); fmi3Status has no Pending.
 */
#ifndef MAGLEV_FMI3_H
#define MAGLEV_FMI3_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef void *fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef float fmi3Float32;
typedef double fmi3Float64;
typedef int8_t fmi3Int8;
typedef uint8_t fmi3UInt8;
typedef int16_t fmi3Int16;
typedef uint16_t fmi3UInt16;
typedef int32_t fmi3Int32;
typedef uint32_t fmi3UInt32;
typedef int64_t fmi3Int64;
typedef uint64_t fmi3UInt64;
typedef bool fmi3Boolean;
typedef char fmi3Char;
typedef const fmi3Char *fmi3String;
typedef uint8_t fmi3Byte;
typedef const fmi3Byte *fmi3Binary;
typedef bool fmi3Clock;

typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef enum {
    fmi3Independent, fmi3Constant, fmi3Fixed, fmi3Tunable, fmi3Discrete, fmi3Dependent
} fmi3DependencyKind;
typedef enum {
    fmi3IntervalNotYetKnown, fmi3IntervalUnchanged, fmi3IntervalChanged
} fmi3IntervalQualifier;

typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String category,
                                       fmi3String message);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64,
                                               fmi3Boolean, fmi3Boolean, fmi3Boolean,
                                               fmi3Boolean, fmi3Boolean *, fmi3Float64 *);
typedef void (*fmi3ClockUpdateCallback)(fmi3InstanceEnvironment);
typedef void (*fmi3LockPreemptionCallback)(void);
typedef void (*fmi3UnlockPreemptionCallback)(void);

#endif
