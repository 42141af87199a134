//! The C functions a co-simulation master calls, bound from the FMU's binary by name: FMI
//! 3.0's (standard sections 2.3 and 4.2.1, fmi3FunctionTypes.h: fmi3Boolean is C's `bool`,
//! fmi3ValueReference a `uint32_t`, fmi3Status an `int`) and FMI 2.0's (standard section 2.1
//! and 4.2, fmi2FunctionTypes.h: fmi2Boolean and fmi2Integer are `int`, fmi2Real `double`,
//! fmi2Component a pointer), written out here in Rust's types. The crate's only unsafe
//! code: every call passes pointers and lengths that this file owns and checks.
#![allow(unsafe_code)]

use crate::archive::Unpacked;
use crate::FmuError;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::Path;
use std::sync::{Arc, Mutex};

type Inst = *mut c_void;
type Status = c_int;
type LogFn = extern "C" fn(*mut c_void, Status, *const c_char, *const c_char);

type InstantiateCs = unsafe extern "C" fn(
    *const c_char, // instanceName
    *const c_char, // instantiationToken
    *const c_char, // resourcePath
    bool,          // visible
    bool,          // loggingOn
    bool,          // eventModeUsed
    bool,          // earlyReturnAllowed
    *const u32,    // requiredIntermediateVariables
    usize,         // nRequiredIntermediateVariables
    *mut c_void,   // instanceEnvironment
    Option<LogFn>, // logMessage
    *const c_void, // intermediateUpdate (none)
) -> Inst;
type EnterInit = unsafe extern "C" fn(Inst, bool, f64, f64, bool, f64) -> Status;
type OneArg = unsafe extern "C" fn(Inst) -> Status;
type Free = unsafe extern "C" fn(Inst);
type GetF64 = unsafe extern "C" fn(Inst, *const u32, usize, *mut f64, usize) -> Status;
type SetF64 = unsafe extern "C" fn(Inst, *const u32, usize, *const f64, usize) -> Status;
type SetI32 = unsafe extern "C" fn(Inst, *const u32, usize, *const i32, usize) -> Status;
type SetU32 = unsafe extern "C" fn(Inst, *const u32, usize, *const u32, usize) -> Status;
type SetBool = unsafe extern "C" fn(Inst, *const u32, usize, *const bool, usize) -> Status;
type SetDebugLogging = unsafe extern "C" fn(Inst, bool, usize, *const *const c_char) -> Status;
type DoStep = unsafe extern "C" fn(Inst, f64, f64, bool, *mut bool, *mut bool, *mut bool, *mut f64) -> Status;

/// FMI 2.0's fmi2CallbackFunctions: the logger (variadic in C: `message` is a printf
/// format; bound here with its five fixed arguments, which every C ABI passes as it passes
/// a non-variadic call's, and the format shown as it is), calloc and free, no
/// asynchronous step, and the environment pointer given back to the logger.
#[repr(C)]
struct Callbacks2 {
    logger: extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char),
    allocate: unsafe extern "C" fn(usize, usize) -> *mut c_void,
    free: unsafe extern "C" fn(*mut c_void),
    step_finished: *const c_void,
    env: *mut c_void,
}

extern "C" {
    fn calloc(n: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

type Instantiate2 = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const Callbacks2,
    c_int,
    c_int,
) -> Inst;
type SetupExperiment2 = unsafe extern "C" fn(Inst, c_int, f64, f64, c_int, f64) -> Status;
type GetReal2 = unsafe extern "C" fn(Inst, *const u32, usize, *mut f64) -> Status;
type SetReal2 = unsafe extern "C" fn(Inst, *const u32, usize, *const f64) -> Status;
type SetInt2 = unsafe extern "C" fn(Inst, *const u32, usize, *const c_int) -> Status;
type DoStep2 = unsafe extern "C" fn(Inst, f64, f64, c_int) -> Status;
type SetDebugLogging2 = unsafe extern "C" fn(Inst, c_int, usize, *const *const c_char) -> Status;

/// fmi2Type's fmi2CoSimulation.
const FMI2_CO_SIMULATION: c_int = 1;

/// fmi3Status values (fmi3FunctionTypes.h; fmi2Status's first five are the same, its
/// sixth, fmi2Pending, an asynchronous step this crate does not ask for).
const OK: Status = 0;
const WARNING: Status = 1;
const DISCARD: Status = 2;
const PENDING: Status = 5;
const FATAL: Status = 4;

fn status_name(s: Status) -> &'static str {
    match s {
        0 => "OK",
        1 => "Warning",
        2 => "Discard",
        3 => "Error",
        4 => "Fatal",
        5 => "Pending",
        _ => "an unknown status",
    }
}

/// FMI 3.0's functions.
struct Fns3 {
    instantiate_cs: InstantiateCs,
    enter_init: EnterInit,
    exit_init: OneArg,
    terminate: OneArg,
    free: Free,
    get_f64: GetF64,
    set_f64: SetF64,
    set_i32: SetI32,
    set_u32: SetU32,
    set_bool: SetBool,
    do_step: DoStep,
    set_debug_logging: SetDebugLogging,
}

/// FMI 2.0's functions.
struct Fns2 {
    instantiate: Instantiate2,
    setup_experiment: SetupExperiment2,
    enter_init: OneArg,
    exit_init: OneArg,
    terminate: OneArg,
    free: Free,
    get_real: GetReal2,
    set_real: SetReal2,
    set_integer: SetInt2,
    set_boolean: SetInt2,
    do_step: DoStep2,
    set_debug_logging: SetDebugLogging2,
}

enum Fns {
    V3(Fns3),
    V2(Fns2),
}

/// The binary, opened, and the functions bound from it. Field order is drop order: the
/// library is closed before its directory is removed.
pub(crate) struct Loaded {
    fns: Fns,
    /// FMI 3.0: the resources directory's path with a trailing separator; FMI 2.0: its
    /// file:// URI.
    resources: CString,
    _lib: libloading::Library,
    _dir: Unpacked,
}

/// A file:// URI of an absolute path (RFC 3986: every byte but the unreserved ones and `/`
/// percent-encoded), as FMI 2.0's fmuResourceLocation is.
fn file_uri(path: &Path) -> String {
    let mut uri = String::from("file://");
    for &b in path.as_os_str().as_encoded_bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            uri.push(b as char);
        } else {
            uri += &format!("%{b:02X}");
        }
    }
    uri
}

impl Loaded {
    /// Opens `binary` (inside `dir`) and binds the functions of FMI `major`; a missing one
    /// is named.
    pub(crate) fn open(dir: Unpacked, binary: &Path, major: crate::FmiMajor) -> Result<Self, FmuError> {
        let unusable = |m: String| FmuError::Unusable(m);
        // SAFETY: loading a library runs its initializers; an FMU's binary is code the user
        // chose to run, as any plugin.
        let lib = unsafe { libloading::Library::new(binary) }
            .map_err(|e| unusable(format!("cannot load the FMU's binary: {e}")))?;
        let version = match major {
            crate::FmiMajor::Fmi3 => "3.0",
            crate::FmiMajor::Fmi2 => "2.0",
        };
        macro_rules! bind {
            ($name:literal, $ty:ty) => {{
                // SAFETY: the symbol's type is the one the standard declares for this name.
                let sym: Result<libloading::Symbol<$ty>, _> = unsafe { lib.get($name.as_bytes()) };
                *sym.map_err(|_| {
                    unusable(format!(
                        "the FMU's binary has no function {} (an FMI {version} binary has)",
                        $name
                    ))
                })?
            }};
        }
        let resources_dir = dir.path().join("resources");
        let (fns, resources) = match major {
            crate::FmiMajor::Fmi3 => (
                Fns::V3(Fns3 {
                    instantiate_cs: bind!("fmi3InstantiateCoSimulation", InstantiateCs),
                    enter_init: bind!("fmi3EnterInitializationMode", EnterInit),
                    exit_init: bind!("fmi3ExitInitializationMode", OneArg),
                    terminate: bind!("fmi3Terminate", OneArg),
                    free: bind!("fmi3FreeInstance", Free),
                    get_f64: bind!("fmi3GetFloat64", GetF64),
                    set_f64: bind!("fmi3SetFloat64", SetF64),
                    set_i32: bind!("fmi3SetInt32", SetI32),
                    set_u32: bind!("fmi3SetUInt32", SetU32),
                    set_bool: bind!("fmi3SetBoolean", SetBool),
                    do_step: bind!("fmi3DoStep", DoStep),
                    set_debug_logging: bind!("fmi3SetDebugLogging", SetDebugLogging),
                }),
                format!("{}/", resources_dir.display()),
            ),
            crate::FmiMajor::Fmi2 => (
                Fns::V2(Fns2 {
                    instantiate: bind!("fmi2Instantiate", Instantiate2),
                    setup_experiment: bind!("fmi2SetupExperiment", SetupExperiment2),
                    enter_init: bind!("fmi2EnterInitializationMode", OneArg),
                    exit_init: bind!("fmi2ExitInitializationMode", OneArg),
                    terminate: bind!("fmi2Terminate", OneArg),
                    free: bind!("fmi2FreeInstance", Free),
                    get_real: bind!("fmi2GetReal", GetReal2),
                    set_real: bind!("fmi2SetReal", SetReal2),
                    set_integer: bind!("fmi2SetInteger", SetInt2),
                    set_boolean: bind!("fmi2SetBoolean", SetInt2),
                    do_step: bind!("fmi2DoStep", DoStep2),
                    set_debug_logging: bind!("fmi2SetDebugLogging", SetDebugLogging2),
                }),
                file_uri(&resources_dir),
            ),
        };
        Ok(Loaded {
            fns,
            resources: CString::new(resources)
                .map_err(|_| unusable("the temporary directory's path holds a NUL".into()))?,
            _lib: lib,
            _dir: dir,
        })
    }
}

/// The messages an instance logged (the last [`LOG_KEPT`]), for the errors that follow them.
#[derive(Default)]
struct Log {
    lines: Mutex<std::collections::VecDeque<String>>,
}

const LOG_KEPT: usize = 8;

/// fmi3LogMessageCallback: keeps the message. It must not unwind into the FMU's C frames:
/// a poisoned lock or a panic is caught and the message dropped.
extern "C" fn log_message(env: *mut c_void, status: Status, category: *const c_char, message: *const c_char) {
    let _ = std::panic::catch_unwind(|| {
        if env.is_null() {
            return;
        }
        // SAFETY: env is the `Log` the instance was created with; it outlives the instance.
        let log = unsafe { &*(env as *const Log) };
        let text = |p: *const c_char| {
            if p.is_null() {
                String::new()
            } else {
                // SAFETY: FMI passes NUL-terminated strings valid for the call.
                unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
            }
        };
        let line = format!("[{} {}] {}", status_name(status), text(category), text(message));
        if let Ok(mut l) = log.lines.lock() {
            if l.len() == LOG_KEPT {
                l.pop_front();
            }
            l.push_back(line);
        }
    });
}

/// fmi2CallbackLogger, its fixed arguments: the message as the FMU wrote it (a printf
/// format whose arguments are not read).
extern "C" fn log_message2(
    env: *mut c_void,
    _instance: *const c_char,
    status: Status,
    category: *const c_char,
    message: *const c_char,
) {
    log_message(env, status, category, message)
}

/// One co-simulation instance of an FMU. Dropping it terminates (if initialized) and frees
/// it, unless the FMU reported a fatal error (after which FMI allows no call at all).
pub struct Instance {
    api: Arc<Loaded>,
    ptr: Inst,
    log: Box<Log>,
    /// FMI 2.0's callbacks, which the FMU may keep a pointer to for its life.
    _callbacks: Option<Box<Callbacks2>>,
    initialized: bool,
    /// A call returned Error: FMI then allows only fmi3FreeInstance (and fmi3Reset).
    failed: bool,
    /// A call returned Fatal (or no instance was made): no call at all.
    fatal: bool,
}

// The instance is used by one thread at a time (FMI allows an instance to move between
// threads, not concurrent calls on it); &mut self on every call keeps it so.
// SAFETY: no call is made through a shared reference.
unsafe impl Send for Instance {}

/// The name of a function in the FMU's version, for errors ("fmi3DoStep", "fmi2DoStep").
fn fname(api: &Loaded, stem: &str) -> String {
    match api.fns {
        Fns::V3(_) => format!("fmi3{stem}"),
        Fns::V2(_) => format!("fmi2{stem}"),
    }
}

impl Instance {
    pub(crate) fn new(
        api: Arc<Loaded>,
        name: &str,
        token: &str,
        log_categories: &[String],
    ) -> Result<Self, FmuError> {
        let unusable = |m: &str| FmuError::Unusable(format!("{m} holds a NUL"));
        let name = CString::new(name).map_err(|_| unusable("the instance name"))?;
        let token = CString::new(token).map_err(|_| unusable("the instantiation token"))?;
        let log = Box::<Log>::default();
        let env = &*log as *const Log as *mut c_void;
        let mut callbacks = None;
        let ptr = match &api.fns {
            // SAFETY: every pointer is valid for the call (the strings are kept until it
            // returns; env lives as long as the instance, in `log`).
            Fns::V3(f) => unsafe {
                (f.instantiate_cs)(
                    name.as_ptr(),
                    token.as_ptr(),
                    api.resources.as_ptr(),
                    false,
                    true,
                    false,
                    false,
                    std::ptr::null(),
                    0,
                    env,
                    Some(log_message),
                    std::ptr::null(),
                )
            },
            Fns::V2(f) => {
                let cb = Box::new(Callbacks2 {
                    logger: log_message2,
                    allocate: calloc,
                    free,
                    step_finished: std::ptr::null(),
                    env,
                });
                let cb_ptr: *const Callbacks2 = &*cb;
                callbacks = Some(cb);
                // SAFETY: as above; the callbacks live as long as the instance.
                unsafe {
                    (f.instantiate)(
                        name.as_ptr(),
                        FMI2_CO_SIMULATION,
                        token.as_ptr(),
                        api.resources.as_ptr(),
                        cb_ptr,
                        0,
                        1,
                    )
                }
            }
        };
        let mut inst = Instance {
            api,
            ptr,
            log,
            _callbacks: callbacks,
            initialized: false,
            failed: false,
            fatal: false,
        };
        if inst.ptr.is_null() {
            inst.fatal = true;
            let what = match inst.api.fns {
                Fns::V3(_) => "fmi3InstantiateCoSimulation",
                Fns::V2(_) => "fmi2Instantiate",
            };
            return Err(FmuError::Unusable(format!(
                "{what} returned no instance{}",
                inst.logged()
            )));
        }
        // Every log category on, so that an FMU that logs only enabled categories says why a
        // call failed: by name where the description declares them (some FMUs read no names
        // as none), else none named (the standard: all).
        let names: Vec<CString> = log_categories
            .iter()
            .filter_map(|c| CString::new(c.as_str()).ok())
            .collect();
        let ptrs: Vec<*const c_char> = names.iter().map(|c| c.as_ptr()).collect();
        // SAFETY: a live instance; ptrs holds ptrs.len() strings that outlive the call (never
        // null, even for none: an FMU that makes a slice of it may not take null).
        let s = unsafe {
            match &inst.api.fns {
                Fns::V3(f) => (f.set_debug_logging)(inst.ptr, true, ptrs.len(), ptrs.as_ptr()),
                Fns::V2(f) => (f.set_debug_logging)(inst.ptr, 1, ptrs.len(), ptrs.as_ptr()),
            }
        };
        let what = fname(&inst.api, "SetDebugLogging");
        inst.check(&what, s)?;
        Ok(inst)
    }

    /// What the FMU logged, as a suffix of an error message ("" if nothing).
    fn logged(&self) -> String {
        let l = self.log.lines.lock().map(|l| l.clone()).unwrap_or_default();
        if l.is_empty() {
            String::new()
        } else {
            format!("; the FMU logged: {}", Vec::from(l).join(" | "))
        }
    }

    fn check(&mut self, what: &str, s: Status) -> Result<(), FmuError> {
        match s {
            OK | WARNING => Ok(()),
            _ => {
                self.failed = true;
                if !(OK..FATAL).contains(&s) {
                    self.fatal = true;
                }
                Err(FmuError::Failed(format!(
                    "{what} returned {}{}",
                    status_name(s),
                    self.logged()
                )))
            }
        }
    }

    /// Enters initialization mode at `start` (no tolerance, no stop time; FMI 2.0: after
    /// fmi2SetupExperiment).
    pub fn enter_initialization(&mut self, start: f64) -> Result<(), FmuError> {
        // SAFETY: a live instance.
        let s = unsafe {
            match &self.api.fns {
                Fns::V3(f) => (f.enter_init)(self.ptr, false, 0.0, start, false, 0.0),
                Fns::V2(f) => {
                    let s = (f.setup_experiment)(self.ptr, 0, 0.0, start, 0, 0.0);
                    if s > WARNING {
                        return self.check("fmi2SetupExperiment", s);
                    }
                    (f.enter_init)(self.ptr)
                }
            }
        };
        let what = fname(&self.api, "EnterInitializationMode");
        self.check(&what, s)
    }

    /// Leaves initialization mode: the instance in step mode.
    pub fn exit_initialization(&mut self) -> Result<(), FmuError> {
        // SAFETY: a live instance.
        let s = unsafe {
            match &self.api.fns {
                Fns::V3(f) => (f.exit_init)(self.ptr),
                Fns::V2(f) => (f.exit_init)(self.ptr),
            }
        };
        let what = fname(&self.api, "ExitInitializationMode");
        self.check(&what, s)?;
        self.initialized = true;
        Ok(())
    }

    pub fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        // SAFETY: both arrays hold n elements.
        let s = unsafe {
            match &self.api.fns {
                Fns::V3(f) => (f.set_f64)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n),
                Fns::V2(f) => (f.set_real)(self.ptr, vrs.as_ptr(), n, values.as_ptr()),
            }
        };
        let what = fname(
            &self.api,
            if matches!(self.api.fns, Fns::V3(_)) {
                "SetFloat64"
            } else {
                "SetReal"
            },
        );
        self.check(&what, s)
    }

    pub fn set_i32(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        // SAFETY: both arrays hold n elements (fmi2Integer is C's int, i32 here).
        let s = unsafe {
            match &self.api.fns {
                Fns::V3(f) => (f.set_i32)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n),
                Fns::V2(f) => (f.set_integer)(self.ptr, vrs.as_ptr(), n, values.as_ptr()),
            }
        };
        let what = fname(
            &self.api,
            if matches!(self.api.fns, Fns::V3(_)) {
                "SetInt32"
            } else {
                "SetInteger"
            },
        );
        self.check(&what, s)
    }

    /// FMI 3.0 only (FMI 2.0 has no UInt32).
    pub fn set_u32(&mut self, vrs: &[u32], values: &[u32]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        let s = match &self.api.fns {
            // SAFETY: both arrays hold n elements.
            Fns::V3(f) => unsafe { (f.set_u32)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n) },
            Fns::V2(_) => return Err(FmuError::Failed("FMI 2.0 has no UInt32".into())),
        };
        self.check("fmi3SetUInt32", s)
    }

    pub fn set_bool(&mut self, vrs: &[u32], values: &[bool]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        let s = match &self.api.fns {
            // SAFETY: both arrays hold n elements.
            Fns::V3(f) => unsafe { (f.set_bool)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n) },
            Fns::V2(f) => {
                // fmi2Boolean is an int.
                let ints: Vec<c_int> = values[..n].iter().map(|&b| c_int::from(b)).collect();
                // SAFETY: both arrays hold n elements.
                unsafe { (f.set_boolean)(self.ptr, vrs.as_ptr(), n, ints.as_ptr()) }
            }
        };
        let what = fname(&self.api, "SetBoolean");
        self.check(&what, s)
    }

    /// The Float64 (FMI 2.0: Real) values of `vrs` into `out` (as many as both hold).
    pub fn get_f64(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), FmuError> {
        let n = vrs.len().min(out.len());
        // SAFETY: both arrays hold n elements.
        let s = unsafe {
            match &self.api.fns {
                Fns::V3(f) => (f.get_f64)(self.ptr, vrs.as_ptr(), n, out.as_mut_ptr(), n),
                Fns::V2(f) => (f.get_real)(self.ptr, vrs.as_ptr(), n, out.as_mut_ptr()),
            }
        };
        let what = fname(
            &self.api,
            if matches!(self.api.fns, Fns::V3(_)) {
                "GetFloat64"
            } else {
                "GetReal"
            },
        );
        self.check(&what, s)
    }

    /// One step from `t` over `h`; a step the FMU did not complete (Discard, Pending, an
    /// early return, a request to terminate) is an error that says so.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        let (mut event, mut terminate, mut early, mut last) = (false, false, false, t);
        let s = match &self.api.fns {
            // SAFETY: the four out-pointers point at locals that outlive the call.
            Fns::V3(f) => unsafe {
                (f.do_step)(
                    self.ptr,
                    t,
                    h,
                    true,
                    &mut event,
                    &mut terminate,
                    &mut early,
                    &mut last,
                )
            },
            // SAFETY: a live instance.
            Fns::V2(f) => unsafe { (f.do_step)(self.ptr, t, h, 1) },
        };
        let what = fname(&self.api, "DoStep");
        if s == DISCARD || s == PENDING {
            self.failed = true;
            return Err(FmuError::Failed(format!(
                "{what} at t = {t} s returned {}: the step was not made{}",
                status_name(s),
                self.logged()
            )));
        }
        self.check(&format!("{what} at t = {t} s"), s)?;
        if terminate {
            return Err(FmuError::Failed(format!(
                "the FMU asked to terminate the simulation at t = {t} s{}",
                self.logged()
            )));
        }
        if early {
            return Err(FmuError::Failed(format!(
                "{what} at t = {t} s returned early at t = {last} s (early return was not allowed){}",
                self.logged()
            )));
        }
        Ok(())
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.fatal {
            return;
        }
        // SAFETY: a live instance, freed once; the library outlives it (Arc).
        unsafe {
            match &self.api.fns {
                Fns::V3(f) => {
                    if self.initialized && !self.failed {
                        (f.terminate)(self.ptr);
                    }
                    (f.free)(self.ptr);
                }
                Fns::V2(f) => {
                    if self.initialized && !self.failed {
                        (f.terminate)(self.ptr);
                    }
                    (f.free)(self.ptr);
                }
            }
        }
    }
}
