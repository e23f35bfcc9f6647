"""A co-simulation host of the standard library only: the plan file of ``tests/c_host/fmu_host.c``,
the same Jacobi loop, no FMPy, no numpy.

:mod:`orchestrator.fmu_build.handoff` runs it with ``python -I -S`` (nothing but the standard library
importable) to show that an FMU needs only the Python runtime; the tests also run it with an
interpreter other than the one that built the FMUs (Debian's statically linked
``/usr/bin/python3``).  Python >= 3.8.

An FMU with ``binaries/x86_64-linux/`` and no ``binaries/linux64/`` is run through FMI 3.0
(``orchestrate build --fmi3``): ``real`` start values and connections with ``fmi3SetFloat64``,
``integer`` ones with ``fmi3SetInt32`` (an Enumeration, ``fmi3SetInt64`` in FMI 3.0, cannot be
set by this host), ``string`` ones with ``fmi3SetString``.

Usage: python3 stdlib_host.py PLAN_FILE   (rows "t,v1,v2,..." on stdout, the FMUs' log on stderr)
"""
import ctypes
import os
import sys

LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_char_p)


class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ctypes.c_void_p),
                ("freeMemory", ctypes.c_void_p), ("stepFinished", ctypes.c_void_p),
                ("componentEnvironment", ctypes.c_void_p)]


def _log(env, instance, status, category, message):
    sys.stderr.write("[%s|%d] %s\n" % ((instance or b"?").decode(), status,
                                        (message or b"").decode("utf-8", "replace")))


#: the FMI 3.0 function of each FMI 2.0 one whose name changed (the rest: fmi2 -> fmi3)
_FMI3_NAMES = {"fmi2GetReal": "fmi3GetFloat64", "fmi2SetReal": "fmi3SetFloat64",
               "fmi2SetInteger": "fmi3SetInt32"}
LOG_MESSAGE3 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
_LOG3 = LOG_MESSAGE3(lambda env, status, category, message: _log(env, b"", status, category, message))


class Fmu:
    def __init__(self, name, unzipdir, model_id, guid):
        self.name = name
        self.guid = guid.encode()
        fmi3 = "%s/binaries/x86_64-linux/%s.so" % (unzipdir, model_id)
        self.fmi3 = os.path.exists(fmi3) and not os.path.isdir("%s/binaries/linux64" % unzipdir)
        if self.fmi3:
            self.resources = ("%s/resources/" % unzipdir).encode()
            self.lib = ctypes.CDLL(fmi3)
            self.lib.fmi3InstantiateCoSimulation.restype = ctypes.c_void_p
            self.c = None
            return
        self.resources = ("file://%s/resources" % unzipdir).encode()
        self.lib = ctypes.CDLL("%s/binaries/linux64/%s.so" % (unzipdir, model_id))
        self.lib.fmi2Instantiate.restype = ctypes.c_void_p
        self.lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                                             ctypes.c_char_p, ctypes.POINTER(Callbacks),
                                             ctypes.c_int, ctypes.c_int]
        for fn in ("fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
                   "fmi2GetReal", "fmi2SetReal", "fmi2SetInteger", "fmi2SetString", "fmi2DoStep",
                   "fmi2Terminate", "fmi2FreeInstance"):
            getattr(self.lib, fn).argtypes = None
        self.c = None

    def call(self, fn, *args):
        if self.fmi3:                   # the FMI 3.0 function of an FMI 2.0 name used below
            fn = str(_FMI3_NAMES.get(fn, str(fn).replace("fmi2", "fmi3")))
            if fn.startswith(("fmi3Get", "fmi3Set")):
                args = args + (args[1],)          # nValues = nValueReferences (scalars)
        status = getattr(self.lib, fn)(ctypes.c_void_p(self.c), *args)
        if status > 1:
            raise SystemExit("stdlib_host: %s of %s returned status %d" % (fn, self.name, status))

    def get_real(self, vr):
        value = ctypes.c_double()
        self.call("fmi2GetReal", ctypes.byref(ctypes.c_uint(vr)), ctypes.c_size_t(1), ctypes.byref(value))
        return value.value

    def set_real(self, vr, value):
        self.call("fmi2SetReal", ctypes.byref(ctypes.c_uint(vr)), ctypes.c_size_t(1),
                  ctypes.byref(ctypes.c_double(value)))


def main(plan_file):
    fmus, starts, links, recs = {}, [], [], []
    n_steps, h = None, None
    with open(plan_file) as plan:
        for line in plan:
            words = line.split()
            if not words or words[0].startswith("#"):
                continue
            kw = words[0]
            if kw == "fmu":
                fmus[words[1]] = Fmu(*words[1:5])
            elif kw in ("real", "integer", "string"):
                text = line.split(None, 3)[3].rstrip("\r\n") if kw == "string" else words[3]
                starts.append((kw, words[1], int(words[2]), text))
            elif kw == "connect":
                links.append((words[1], int(words[2]), words[3], int(words[4])))
            elif kw == "record":
                recs.append((words[1], int(words[2])))
            elif kw == "run":
                n_steps, h = int(words[1]), float(words[2])
            else:
                raise SystemExit("stdlib_host: unknown keyword %r" % kw)
    if n_steps is None or h is None:
        raise SystemExit("stdlib_host: the plan has no 'run N_STEPS STEP_SIZE' line")
    callbacks = Callbacks(LOGGER(_log), None, None, None, None)
    for f in fmus.values():
        if f.fmi3:
            f.c = f.lib.fmi3InstantiateCoSimulation(
                f.name.encode(), f.guid, f.resources, ctypes.c_bool(False), ctypes.c_bool(True),
                ctypes.c_bool(False), ctypes.c_bool(False), None, ctypes.c_size_t(0), None, _LOG3, None)
        else:
            f.c = f.lib.fmi2Instantiate(f.name.encode(), 1, f.guid, f.resources, ctypes.byref(callbacks), 0, 1)
        if not f.c:
            raise SystemExit("stdlib_host: instantiation of %s failed" % f.name)
        if f.fmi3:
            f.call("fmi3EnterInitializationMode", ctypes.c_bool(False), ctypes.c_double(0.0),
                   ctypes.c_double(0.0), ctypes.c_bool(True), ctypes.c_double(n_steps * h))
        else:
            f.call("fmi2SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 1,
                   ctypes.c_double(n_steps * h))
            f.call("fmi2EnterInitializationMode")
        for kind, name, vr, text in starts:
            if name != f.name:
                continue
            ref = ctypes.byref(ctypes.c_uint(vr))
            if kind == "real":
                f.set_real(vr, float(text))
            elif kind == "integer":
                f.call("fmi2SetInteger", ref, ctypes.c_size_t(1), ctypes.byref(ctypes.c_int(int(text))))
            else:
                f.call("fmi2SetString", ref, ctypes.c_size_t(1),
                       ctypes.byref(ctypes.c_char_p(text.encode())))
        f.call("fmi2ExitInitializationMode")
    out = []
    for k in range(n_steps + 1):
        t = k * h
        values = [fmus[src].get_real(svr) for src, svr, _, _ in links]
        row = [fmus[name].get_real(vr) for name, vr in recs]
        for (_, _, dst, dvr), value in zip(links, values, strict=True):
            fmus[dst].set_real(dvr, value)
        out.append(",".join(repr(v) for v in [t] + row))
        if k == n_steps:
            break
        for f in fmus.values():
            if f.fmi3:
                flags = [ctypes.c_bool() for _ in range(3)]
                last = ctypes.c_double()
                f.call("fmi3DoStep", ctypes.c_double(t), ctypes.c_double(h), ctypes.c_bool(True),
                       *[ctypes.byref(b) for b in flags], ctypes.byref(last))
                if flags[1].value:
                    raise SystemExit("stdlib_host: %s asks to terminate at t = %r" % (f.name, t))
            else:
                f.call("fmi2DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)
    for f in reversed(list(fmus.values())):
        f.call("fmi2Terminate")
        getattr(f.lib, "fmi3FreeInstance" if f.fmi3 else "fmi2FreeInstance")(ctypes.c_void_p(f.c))
    sys.stdout.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])
