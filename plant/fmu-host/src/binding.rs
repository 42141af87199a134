//! The FMI 3.0 C functions a co-simulation master calls, bound from the FMU's binary by
//! name (FMI 3.0 standard, sections 2.3 and 4.2.1; the signatures of fmi3FunctionTypes.h,
//! written out here in Rust's types: fmi3Boolean is C's `bool`, fmi3ValueReference a
//! `uint32_t`, fmi3Status an `int`). The crate's only unsafe code: every call passes
//! pointers and lengths that this file owns and checks.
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

/// fmi3Status values (fmi3FunctionTypes.h).
const OK: Status = 0;
const WARNING: Status = 1;
const DISCARD: Status = 2;
const FATAL: Status = 4;

fn status_name(s: Status) -> &'static str {
    match s {
        0 => "OK",
        1 => "Warning",
        2 => "Discard",
        3 => "Error",
        4 => "Fatal",
        _ => "an unknown status",
    }
}

/// The binary, opened, and the functions bound from it. Field order is drop order: the
/// library is closed before its directory is removed.
pub(crate) struct Loaded {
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
    resources: CString,
    _lib: libloading::Library,
    _dir: Unpacked,
}

impl Loaded {
    /// Opens `binary` (inside `dir`) and binds the functions; a missing one is named.
    pub(crate) fn open(dir: Unpacked, binary: &Path) -> Result<Self, FmuError> {
        let unusable = |m: String| FmuError::Unusable(m);
        // SAFETY: loading a library runs its initializers; an FMU's binary is code the user
        // chose to run, as any plugin.
        let lib = unsafe { libloading::Library::new(binary) }
            .map_err(|e| unusable(format!("cannot load the FMU's binary: {e}")))?;
        macro_rules! bind {
            ($name:literal, $ty:ty) => {{
                // SAFETY: the symbol's type is the one FMI 3.0 declares for this name.
                let sym: Result<libloading::Symbol<$ty>, _> = unsafe { lib.get($name.as_bytes()) };
                *sym.map_err(|_| {
                    unusable(format!(
                        "the FMU's binary has no function {} (an FMI 3.0 binary has)",
                        $name
                    ))
                })?
            }};
        }
        let resources = format!("{}/", dir.path().join("resources").display());
        Ok(Loaded {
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

/// One co-simulation instance of an FMU. Dropping it terminates (if initialized) and frees
/// it, unless the FMU reported a fatal error (after which FMI allows no call at all).
pub struct Instance {
    api: Arc<Loaded>,
    ptr: Inst,
    log: Box<Log>,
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
        // SAFETY: every pointer is valid for the call (the strings are kept until it
        // returns; env lives as long as the instance, in `log`).
        let ptr = unsafe {
            (api.instantiate_cs)(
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
        };
        let mut inst = Instance {
            api,
            ptr,
            log,
            initialized: false,
            failed: false,
            fatal: false,
        };
        if inst.ptr.is_null() {
            inst.fatal = true;
            return Err(FmuError::Unusable(format!(
                "fmi3InstantiateCoSimulation returned no instance{}",
                inst.logged()
            )));
        }
        // Every log category on, so that an FMU that logs only enabled categories says why a
        // call failed: by name where the description declares them (some FMUs read no names
        // as none), else none named (FMI 3.0: all).
        let names: Vec<CString> = log_categories
            .iter()
            .filter_map(|c| CString::new(c.as_str()).ok())
            .collect();
        let ptrs: Vec<*const c_char> = names.iter().map(|c| c.as_ptr()).collect();
        // SAFETY: a live instance; ptrs holds ptrs.len() strings that outlive the call.
        let s = unsafe {
            (inst.api.set_debug_logging)(
                inst.ptr,
                true,
                ptrs.len(),
                // Never null, even for none: an FMU that makes a slice of it may not take null.
                ptrs.as_ptr(),
            )
        };
        inst.check("fmi3SetDebugLogging", s)?;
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

    /// fmi3EnterInitializationMode at `start` (no tolerance, no stop time).
    pub fn enter_initialization(&mut self, start: f64) -> Result<(), FmuError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.api.enter_init)(self.ptr, false, 0.0, start, false, 0.0) };
        self.check("fmi3EnterInitializationMode", s)
    }

    /// fmi3ExitInitializationMode: the instance in step mode.
    pub fn exit_initialization(&mut self) -> Result<(), FmuError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.api.exit_init)(self.ptr) };
        self.check("fmi3ExitInitializationMode", s)?;
        self.initialized = true;
        Ok(())
    }

    pub fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        // SAFETY: both arrays hold n elements.
        let s = unsafe { (self.api.set_f64)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n) };
        self.check("fmi3SetFloat64", s)
    }

    pub fn set_i32(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        // SAFETY: both arrays hold n elements.
        let s = unsafe { (self.api.set_i32)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n) };
        self.check("fmi3SetInt32", s)
    }

    pub fn set_u32(&mut self, vrs: &[u32], values: &[u32]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        // SAFETY: both arrays hold n elements.
        let s = unsafe { (self.api.set_u32)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n) };
        self.check("fmi3SetUInt32", s)
    }

    pub fn set_bool(&mut self, vrs: &[u32], values: &[bool]) -> Result<(), FmuError> {
        let n = vrs.len().min(values.len());
        // SAFETY: both arrays hold n elements.
        let s = unsafe { (self.api.set_bool)(self.ptr, vrs.as_ptr(), n, values.as_ptr(), n) };
        self.check("fmi3SetBoolean", s)
    }

    /// The Float64 values of `vrs` into `out` (as many as both hold).
    pub fn get_f64(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), FmuError> {
        let n = vrs.len().min(out.len());
        // SAFETY: both arrays hold n elements.
        let s = unsafe { (self.api.get_f64)(self.ptr, vrs.as_ptr(), n, out.as_mut_ptr(), n) };
        self.check("fmi3GetFloat64", s)
    }

    /// fmi3DoStep from `t` over `h`; a step the FMU did not complete (Discard, an early
    /// return, a request to terminate) is an error that says so.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        let (mut event, mut terminate, mut early, mut last) = (false, false, false, t);
        // SAFETY: the four out-pointers point at locals that outlive the call.
        let s = unsafe {
            (self.api.do_step)(
                self.ptr,
                t,
                h,
                true,
                &mut event,
                &mut terminate,
                &mut early,
                &mut last,
            )
        };
        if s == DISCARD {
            self.failed = true;
            return Err(FmuError::Failed(format!(
                "fmi3DoStep at t = {t} s discarded the step (done to t = {last} s){}",
                self.logged()
            )));
        }
        self.check(&format!("fmi3DoStep at t = {t} s"), s)?;
        if terminate {
            return Err(FmuError::Failed(format!(
                "the FMU asked to terminate the simulation at t = {t} s{}",
                self.logged()
            )));
        }
        if early {
            return Err(FmuError::Failed(format!(
                "fmi3DoStep at t = {t} s returned early at t = {last} s (early return was not allowed){}",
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
            if self.initialized && !self.failed {
                (self.api.terminate)(self.ptr);
            }
            (self.api.free)(self.ptr);
        }
    }
}
