//! LAMMPS through its C library interface (`library.h`), loaded at run time.
//!
//! LAMMPS is GPL v2: this project ships none of it and links nothing of it at build time. The shared
//! library (`liblammps.so.0`: the Debian `liblammps0` package, or the PyPI wheel `lammps`) is opened with
//! `dlopen` when a scene asks for it, and the ~20 functions used here are bound by hand (the same
//! declarations fit the Debian 2021 library and the 2025 wheel; `-DLAMMPS_SMALLBIG`: bigint = i64,
//! tagint = imageint = i32, checked at open). Every `unsafe` of the project's LAMMPS support is in this
//! module.
//!
//! What a caller gets ([`Lammps`]): commands, atoms created from arrays, the local per-atom arrays
//! (positions, velocities, forces, image flags, ids — local order, which is not id order), global
//! settings, the `thermo_pe` compute, and a `fix external … pf/callback` hook run at LAMMPS's
//! post_force stage of every step ([`Lammps::run_with`]).
//!
//! Errors: the Debian library has no C++ exceptions, so any LAMMPS error ends the process with exit code
//! 1; its message is then only in the log file ([`Lammps::log_tail`]). Callers validate their inputs
//! first. Libraries built with exceptions (the wheel) report errors instead: [`Lammps::command`] and
//! [`Lammps::run_with`] return LAMMPS's message, one line ("LAMMPS: ERROR: …").
//!
//! The wheel's library needs `libmpi.so.12` (the PyPI `mpich` package, `<venv>/lib`): `LD_LIBRARY_PATH`
//! suffices, since `dlopen` resolves a library's dependencies through it (`tests/lammps-wheel.sh`).

#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::{Path, PathBuf};

/// An error of the LAMMPS adapter: one line, naming what failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct LammpsError(pub String);

type R<T> = std::result::Result<T, LammpsError>;

/// The `fix external` callback of a `-DLAMMPS_SMALLBIG` library: (context, timestep, nlocal, ids,
/// x, fexternal).
type ExternalFn =
    unsafe extern "C" fn(*mut c_void, i64, c_int, *mut i32, *mut *mut f64, *mut *mut f64);

struct Api {
    open_no_mpi: unsafe extern "C" fn(c_int, *mut *mut c_char, *mut *mut c_void) -> *mut c_void,
    close: unsafe extern "C" fn(*mut c_void),
    command: unsafe extern "C" fn(*mut c_void, *const c_char) -> *mut c_char,
    extract_setting: unsafe extern "C" fn(*mut c_void, *const c_char) -> c_int,
    extract_global: unsafe extern "C" fn(*mut c_void, *const c_char) -> *mut c_void,
    extract_atom: unsafe extern "C" fn(*mut c_void, *const c_char) -> *mut c_void,
    extract_compute: unsafe extern "C" fn(*mut c_void, *const c_char, c_int, c_int) -> *mut c_void,
    get_natoms: unsafe extern "C" fn(*mut c_void) -> f64,
    create_atoms: unsafe extern "C" fn(
        *mut c_void,
        c_int,
        *const i32,
        *const c_int,
        *const f64,
        *const f64,
        *const i32,
        c_int,
    ) -> c_int,
    set_fix_external_callback:
        unsafe extern "C" fn(*mut c_void, *const c_char, ExternalFn, *mut c_void),
    has_error: unsafe extern "C" fn(*mut c_void) -> c_int,
    get_last_error_message: unsafe extern "C" fn(*mut c_void, *mut c_char, c_int) -> c_int,
    config_has_exceptions: unsafe extern "C" fn() -> c_int,
    config_has_package: unsafe extern "C" fn(*const c_char) -> c_int,
    has_style: unsafe extern "C" fn(*mut c_void, *const c_char, *const c_char) -> c_int,
    version: unsafe extern "C" fn(*mut c_void) -> c_int,
}

/// The library file names tried, in order, when no path is given: the Debian package's and the generic
/// soname (found through `LD_LIBRARY_PATH` and the loader's cache).
pub const DEFAULT_LIBRARIES: [&str; 2] =
    ["/usr/lib/x86_64-linux-gnu/liblammps.so.0", "liblammps.so.0"];

/// How to get LAMMPS, for the "not found" error.
pub const INSTALL_HINT: &str =
    "install it with `apt install liblammps0 lammps-data` (Debian/Ubuntu) or `pip install lammps mpich` (then the library is `site-packages/lammps/liblammps.so.0` and the venv's `lib`, which holds its libmpi.so.12, goes on LD_LIBRARY_PATH; tests/lammps-wheel.sh), or name the library with `md.lammps.library` / ATP_LAMMPS_LIBRARY";

fn load(path: &Path) -> R<(libloading::Library, Api)> {
    // SAFETY: opening a shared library runs its initialisers; liblammps's are LAMMPS's own static
    // constructors (style registries), which have no preconditions.
    let lib = unsafe { libloading::Library::new(path) }
        .map_err(|e| LammpsError(format!("{}: {e}", path.display())))?;
    macro_rules! sym {
        ($name:literal) => {{
            // SAFETY: the symbol's type is the declaration of library.h (module docs); it is copied
            // out of the `Symbol` and used only while `lib` is alive (both live in `Lammps`).
            let s = unsafe { lib.get(concat!($name, "\0").as_bytes()) }.map_err(|e| {
                LammpsError(format!("{}: no symbol `{}` ({e})", path.display(), $name))
            })?;
            *s
        }};
    }
    let api = Api {
        open_no_mpi: sym!("lammps_open_no_mpi"),
        close: sym!("lammps_close"),
        command: sym!("lammps_command"),
        extract_setting: sym!("lammps_extract_setting"),
        extract_global: sym!("lammps_extract_global"),
        extract_atom: sym!("lammps_extract_atom"),
        extract_compute: sym!("lammps_extract_compute"),
        get_natoms: sym!("lammps_get_natoms"),
        create_atoms: sym!("lammps_create_atoms"),
        set_fix_external_callback: sym!("lammps_set_fix_external_callback"),
        has_error: sym!("lammps_has_error"),
        get_last_error_message: sym!("lammps_get_last_error_message"),
        config_has_exceptions: sym!("lammps_config_has_exceptions"),
        config_has_package: sym!("lammps_config_has_package"),
        has_style: sym!("lammps_has_style"),
        version: sym!("lammps_version"),
    };
    Ok((lib, api))
}

/// The per-atom arrays of the local atoms, local order (rows of 3 components: z is 0 in 2D). Valid for
/// the duration of one callback, or until the next command outside a run.
pub struct Atoms<'a> {
    /// Atom ids (LAMMPS tags, 1..=N).
    pub id: &'a [i32],
    /// Atom types.
    pub kind: &'a [c_int],
    /// Positions (wrapped into the box), length.
    pub x: &'a mut [f64],
    /// Velocities, length/time.
    pub v: &'a mut [f64],
    /// Forces of the current step, force (in the callback: before `fexternal` is added).
    pub f: &'a [f64],
    /// Packed image flags (10 bits per axis, offset 512).
    pub image: &'a mut [i32],
    /// `fix external` forces (in the callback only; empty otherwise), force.
    pub fext: &'a mut [f64],
}

/// Unpacked image flags of one packed `imageint` (`-DLAMMPS_SMALLBIG`: 10 bits per axis).
pub fn unpack_image(img: i32) -> [i32; 3] {
    const MASK: i32 = 1023;
    const MAX: i32 = 512;
    [
        (img & MASK) - MAX,
        ((img >> 10) & MASK) - MAX,
        (img >> 20) - MAX,
    ]
}

/// Packed image flags of three per-axis counts.
pub fn pack_image(i: [i32; 3]) -> i32 {
    ((i[2] + 512) << 20) | (((i[1] + 512) & 1023) << 10) | ((i[0] + 512) & 1023)
}

/// Owned copies of the local atoms' arrays ([`Lammps::local`]).
#[derive(Debug, Clone, Default)]
pub struct Local {
    /// Atom ids.
    pub id: Vec<i32>,
    /// Positions (wrapped), 3 per atom, length.
    pub x: Vec<f64>,
    /// Velocities, 3 per atom, length/time.
    pub v: Vec<f64>,
    /// Forces, 3 per atom, force.
    pub f: Vec<f64>,
    /// Packed image flags.
    pub image: Vec<i32>,
}

type Callback<'a> = dyn FnMut(i64, &mut Atoms) -> Result<(), String> + 'a;

struct Ctx<'a, 'b> {
    lmp: *mut c_void,
    api: &'b Api,
    cb: &'b mut Callback<'a>,
    error: Option<String>,
}

/// The context registered while no [`Lammps::run_with`] is in progress: recognised by address, never
/// dereferenced. Not null, because LAMMPS 2025 (the PyPI wheel) refuses to run a `pf/callback` fix whose
/// context pointer is null ("Fix external callback function not set"), where the 2021 library only
/// checks the function.
static IDLE: u8 = 0;

fn idle_ptr() -> *mut c_void {
    std::ptr::addr_of!(IDLE) as *mut c_void
}

unsafe extern "C" fn trampoline(
    ptr: *mut c_void,
    step: i64,
    nlocal: c_int,
    ids: *mut i32,
    x: *mut *mut f64,
    fext: *mut *mut f64,
) {
    if nlocal <= 0 || fext.is_null() {
        return;
    }
    // `fexternal` starts unzeroed: clear it every call, the callback may then add forces.
    // SAFETY: fexternal has nlocal rows of 3, contiguous behind the row pointer.
    unsafe { std::slice::from_raw_parts_mut(*fext, 3 * nlocal as usize).fill(0.0) };
    if ptr.is_null() || ptr == idle_ptr() {
        return;
    }
    // SAFETY: `ptr` is the `Ctx` that `run_with` registered for the duration of its `run` command (and
    // unregistered before returning); the arrays have `nlocal` rows of 3 (LAMMPS stores x, v, f and
    // fexternal as contiguous nmax × 3 blocks behind the row pointers) and stay put during the call.
    let ctx = unsafe { &mut *(ptr as *mut Ctx) };
    if ctx.error.is_some() {
        return;
    }
    let n = nlocal as usize;
    let get = |name: &str| {
        let c = CString::new(name).expect("static name");
        // SAFETY: `extract_atom` on a live handle with a known name.
        unsafe { (ctx.api.extract_atom)(ctx.lmp, c.as_ptr()) }
    };
    let (v, f, image, kind) = (get("v"), get("f"), get("image"), get("type"));
    if [v, f, image, kind].iter().any(|p| p.is_null()) || x.is_null() || fext.is_null() {
        ctx.error = Some("fix external callback: LAMMPS returned no per-atom arrays".into());
        return;
    }
    let mut atoms = unsafe {
        Atoms {
            id: std::slice::from_raw_parts(ids, n),
            kind: std::slice::from_raw_parts(kind as *const c_int, n),
            x: std::slice::from_raw_parts_mut(*x, 3 * n),
            v: std::slice::from_raw_parts_mut(*(v as *mut *mut f64), 3 * n),
            f: std::slice::from_raw_parts(*(f as *mut *mut f64), 3 * n),
            image: std::slice::from_raw_parts_mut(image as *mut i32, n),
            fext: std::slice::from_raw_parts_mut(*fext, 3 * n),
        }
    };
    let cb = &mut ctx.cb;
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| cb(step, &mut atoms))) {
        Ok(Ok(())) => {}
        Ok(Err(e)) => ctx.error = Some(e),
        Err(_) => ctx.error = Some("fix external callback panicked".into()),
    }
}

static IN_LAMMPS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
static EXIT_LOG: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);

extern "C" {
    fn atexit(cb: extern "C" fn()) -> c_int;
}

extern "C" fn on_exit() {
    if !IN_LAMMPS.load(std::sync::atomic::Ordering::SeqCst) {
        return;
    }
    let path = EXIT_LOG.lock().ok().and_then(|g| g.clone());
    if let Some(p) = path {
        eprintln!(
            "LAMMPS ended the process during a command (this library has no C++ exceptions); the end of its log {}:\n{}",
            p.display(),
            log_tail(&p, 12)
        );
    }
}

/// Marks a LAMMPS call in progress for the exit report.
struct InLammps;
impl InLammps {
    fn enter() -> InLammps {
        IN_LAMMPS.store(true, std::sync::atomic::Ordering::SeqCst);
        InLammps
    }
}
impl Drop for InLammps {
    fn drop(&mut self) {
        IN_LAMMPS.store(false, std::sync::atomic::Ordering::SeqCst);
    }
}

/// One LAMMPS instance (serial, no MPI), with its log file.
pub struct Lammps {
    handle: *mut c_void,
    api: Api,
    _lib: libloading::Library,
    library: PathBuf,
    log: PathBuf,
    exceptions: bool,
}

// SAFETY: the handle is used by one thread at a time (every method takes `&mut self` or reads only);
// LAMMPS instances are independent of the thread that created them.
unsafe impl Send for Lammps {}

impl Lammps {
    /// Opens the library (`library`, or the [`DEFAULT_LIBRARIES`]) and starts an instance writing its log
    /// to `log` (screen output off). Errors: the library is missing or not a LAMMPS library (the message
    /// names every file tried and how to install one), or its integer sizes are not SMALLBIG.
    pub fn open(library: Option<&Path>, log: &Path) -> R<Lammps> {
        Lammps::open_with(library, log, &[])
    }

    /// [`Lammps::open`] with extra command-line arguments for the instance (after `-log … -screen none
    /// -nocite`), e.g. `-sf omp -pk omp 2`: the settings that LAMMPS accepts only before the box exists.
    /// A switch of a package the library lacks ends the process (libraries without exceptions): check
    /// with [`has_package`] first.
    pub fn open_with(library: Option<&Path>, log: &Path, extra: &[String]) -> R<Lammps> {
        let (path, lib, api) = load_first(library)?;
        let mut args = vec![
            "atp".to_string(),
            "-log".into(),
            log.display().to_string(),
            "-screen".into(),
            "none".into(),
            "-nocite".into(),
        ];
        args.extend_from_slice(extra);
        let cargs: Vec<CString> = args
            .iter()
            .map(|a| CString::new(a.as_str()).map_err(|_| LammpsError(format!("NUL in {a:?}"))))
            .collect::<R<_>>()?;
        let mut argv: Vec<*mut c_char> = cargs.iter().map(|c| c.as_ptr() as *mut c_char).collect();
        // SAFETY: argv holds argc valid C strings that outlive the call; LAMMPS copies what it keeps.
        let handle = unsafe {
            (api.open_no_mpi)(argv.len() as c_int, argv.as_mut_ptr(), std::ptr::null_mut())
        };
        if handle.is_null() {
            return Err(LammpsError(format!(
                "{}: lammps_open_no_mpi failed (see {})",
                path.display(),
                log.display()
            )));
        }
        // SAFETY: a plain function of the library without arguments.
        let exceptions = unsafe { (api.config_has_exceptions)() } != 0;
        if !exceptions {
            static ONCE: std::sync::Once = std::sync::Once::new();
            // SAFETY: registers a plain `extern "C"` function once; it only reads statics and prints.
            ONCE.call_once(|| unsafe {
                atexit(on_exit);
            });
            if let Ok(mut g) = EXIT_LOG.lock() {
                *g = Some(log.to_path_buf());
            }
        }
        let lmp = Lammps {
            handle,
            api,
            _lib: lib,
            library: path,
            log: log.to_path_buf(),
            exceptions,
        };
        for (name, want) in [("bigint", 8), ("tagint", 4), ("imageint", 4)] {
            let got = lmp.setting(name);
            if got != want {
                return Err(LammpsError(format!(
                    "{}: {name} is {got} bytes, this adapter needs {want} (a -DLAMMPS_SMALLBIG build)",
                    lmp.library.display()
                )));
            }
        }
        Ok(lmp)
    }

    /// The library file in use.
    pub fn library(&self) -> &Path {
        &self.library
    }

    /// The log file.
    pub fn log(&self) -> &Path {
        &self.log
    }

    /// LAMMPS's version date as an integer (e.g. 20210929).
    pub fn version(&self) -> i32 {
        // SAFETY: live handle.
        unsafe { (self.api.version)(self.handle) }
    }

    /// Whether LAMMPS errors come back as errors (a library built with exceptions) rather than ending
    /// the process.
    pub fn has_exceptions(&self) -> bool {
        self.exceptions
    }

    /// The last `n` lines of the log file (what LAMMPS said before an error).
    pub fn log_tail(&self, n: usize) -> String {
        log_tail(&self.log, n)
    }

    fn setting(&self, name: &str) -> i32 {
        let c = CString::new(name).expect("static name");
        // SAFETY: live handle, valid C string.
        unsafe { (self.api.extract_setting)(self.handle, c.as_ptr()) }
    }

    /// The pending error of a library with exceptions (reading it clears it), as one line: LAMMPS 2025
    /// appends "Last input line: …" and a caret line, which the callers' messages replace by the command.
    fn last_error(&self) -> Option<String> {
        // SAFETY: live handle; the buffer is writable for its length and LAMMPS NUL-terminates what it
        // writes into it.
        unsafe {
            if (self.api.has_error)(self.handle) == 0 {
                return None;
            }
            let mut buf = vec![0 as c_char; 2048];
            (self.api.get_last_error_message)(self.handle, buf.as_mut_ptr(), buf.len() as c_int);
            let msg = CStr::from_ptr(buf.as_ptr()).to_string_lossy();
            let first = msg.lines().map(str::trim).find(|l| !l.is_empty());
            Some(first.unwrap_or("unknown LAMMPS error").to_string())
        }
    }

    /// Runs one LAMMPS command. Errors (libraries with exceptions): LAMMPS's own message.
    pub fn command(&mut self, cmd: &str) -> R<()> {
        let c = CString::new(cmd).map_err(|_| LammpsError(format!("NUL in command {cmd:?}")))?;
        let _in = InLammps::enter();
        // SAFETY: live handle, valid C string; the returned pointer (the command name) is not kept.
        unsafe { (self.api.command)(self.handle, c.as_ptr()) };
        match self.last_error() {
            Some(e) => Err(LammpsError(format!("LAMMPS: {e} (command `{cmd}`)"))),
            None => Ok(()),
        }
    }

    /// Runs several commands, one per line.
    pub fn commands(&mut self, lines: &str) -> R<()> {
        for l in lines.lines().map(str::trim).filter(|l| !l.is_empty()) {
            self.command(l)?;
        }
        Ok(())
    }

    /// Whether the library has `name` of `category` (`"pair"`, `"fix"`, …).
    pub fn has_style(&self, category: &str, name: &str) -> bool {
        let (c, n) = (CString::new(category), CString::new(name));
        let (Ok(c), Ok(n)) = (c, n) else { return false };
        // SAFETY: live handle, valid C strings.
        unsafe { (self.api.has_style)(self.handle, c.as_ptr(), n.as_ptr()) != 0 }
    }

    /// Number of atoms.
    pub fn natoms(&self) -> usize {
        // SAFETY: live handle.
        unsafe { (self.api.get_natoms)(self.handle) as usize }
    }

    /// A global `double` (`"dt"`, `"ftm2v"`, `"mvv2e"`, `"boltz"`, …); `None` if LAMMPS has no such name.
    pub fn global_f64(&self, name: &str) -> Option<f64> {
        let c = CString::new(name).ok()?;
        // SAFETY: live handle; the names asked for are doubles in LAMMPS (caller's contract).
        unsafe {
            let p = (self.api.extract_global)(self.handle, c.as_ptr()) as *const f64;
            (!p.is_null()).then(|| *p)
        }
    }

    /// A global `int` (`"nlocal"`, …).
    pub fn global_i32(&self, name: &str) -> Option<i32> {
        let c = CString::new(name).ok()?;
        // SAFETY: live handle; the names asked for are ints in LAMMPS (caller's contract).
        unsafe {
            let p = (self.api.extract_global)(self.handle, c.as_ptr()) as *const c_int;
            (!p.is_null()).then(|| *p)
        }
    }

    /// The current timestep.
    pub fn timestep(&self) -> i64 {
        let c = CString::new("ntimestep").expect("static name");
        // SAFETY: live handle; ntimestep is a bigint (i64).
        unsafe {
            let p = (self.api.extract_global)(self.handle, c.as_ptr()) as *const i64;
            if p.is_null() {
                0
            } else {
                *p
            }
        }
    }

    /// Total potential energy of the last step whose energy was tallied (the last step of every `run`),
    /// energy: the `thermo_pe` compute.
    pub fn potential_energy(&self) -> R<f64> {
        let c = CString::new("thermo_pe").expect("static name");
        // SAFETY: live handle; style 0 / type 0 = a global scalar (a double).
        let p = unsafe { (self.api.extract_compute)(self.handle, c.as_ptr(), 0, 0) } as *const f64;
        if let Some(e) = self.last_error() {
            return Err(LammpsError(format!("LAMMPS: {e}")));
        }
        if p.is_null() {
            return Err(LammpsError("LAMMPS has no `thermo_pe` compute".into()));
        }
        // SAFETY: non-null pointer to the compute's scalar.
        Ok(unsafe { *p })
    }

    /// Creates atoms: ids (1..), types, positions and velocities (3 per atom; wrapped into the box),
    /// packed image flags. Returns the number created.
    pub fn create_atoms(
        &mut self,
        id: &[i32],
        kind: &[i32],
        x: &[f64],
        v: &[f64],
        image: &[i32],
    ) -> R<usize> {
        let n = id.len();
        if kind.len() != n || x.len() != 3 * n || v.len() != 3 * n || image.len() != n {
            return Err(LammpsError(
                "create_atoms: arrays of different lengths".into(),
            ));
        }
        // SAFETY: live handle; every array has n entries (× 3) as checked; LAMMPS copies them.
        let made = unsafe {
            (self.api.create_atoms)(
                self.handle,
                n as c_int,
                id.as_ptr(),
                kind.as_ptr(),
                x.as_ptr(),
                v.as_ptr(),
                image.as_ptr(),
                0,
            )
        };
        if let Some(e) = self.last_error() {
            return Err(LammpsError(format!("LAMMPS: {e} (create_atoms)")));
        }
        Ok(made.max(0) as usize)
    }

    /// The local atoms' arrays (outside a run). `fext` is empty.
    pub fn atoms(&mut self) -> R<Atoms<'_>> {
        let n = self.global_i32("nlocal").unwrap_or(0).max(0) as usize;
        let get = |name: &str| {
            let c = CString::new(name).expect("static name");
            // SAFETY: live handle, known name.
            unsafe { (self.api.extract_atom)(self.handle, c.as_ptr()) }
        };
        let (id, kind, x, v, f, image) = (
            get("id"),
            get("type"),
            get("x"),
            get("v"),
            get("f"),
            get("image"),
        );
        if [id, kind, x, v, f, image].iter().any(|p| p.is_null()) {
            return Err(LammpsError(
                "LAMMPS returned no per-atom arrays (no atoms yet?)".into(),
            ));
        }
        // SAFETY: the arrays have nlocal rows (× 3, contiguous behind the row pointers) and are not
        // reallocated while `self` is borrowed (no command can run).
        Ok(unsafe {
            Atoms {
                id: std::slice::from_raw_parts(id as *const i32, n),
                kind: std::slice::from_raw_parts(kind as *const c_int, n),
                x: std::slice::from_raw_parts_mut(*(x as *mut *mut f64), 3 * n),
                v: std::slice::from_raw_parts_mut(*(v as *mut *mut f64), 3 * n),
                f: std::slice::from_raw_parts(*(f as *mut *mut f64), 3 * n),
                image: std::slice::from_raw_parts_mut(image as *mut i32, n),
                fext: &mut [],
            }
        })
    }

    /// Registers the callback of the `fix external` named `fix_id` with the idle context: LAMMPS refuses
    /// to run a callback fix without a callback (2021) or with a null context (2025), an exit in
    /// libraries without exceptions. The registered function zeroes `fexternal` and does nothing else.
    pub fn idle_callback(&mut self, fix_id: &str) -> R<()> {
        let id = CString::new(fix_id).map_err(|_| LammpsError("NUL in fix id".into()))?;
        // SAFETY: live handle, valid C string; the idle context is a static that the trampoline
        // recognises by address and never dereferences.
        unsafe {
            (self.api.set_fix_external_callback)(self.handle, id.as_ptr(), trampoline, idle_ptr())
        };
        match self.last_error() {
            Some(e) => Err(LammpsError(format!(
                "LAMMPS: {e} (fix external callback of `{fix_id}`)"
            ))),
            None => Ok(()),
        }
    }

    /// Copies of the local atoms' arrays (outside a run): (ids, positions, velocities, forces, packed
    /// image flags), local order, 3 per atom for the vectors.
    pub fn local(&self) -> R<Local> {
        let n = self.global_i32("nlocal").unwrap_or(0).max(0) as usize;
        let get = |name: &str| {
            let c = CString::new(name).expect("static name");
            // SAFETY: live handle, known name.
            unsafe { (self.api.extract_atom)(self.handle, c.as_ptr()) }
        };
        let (id, x, v, f, image) = (get("id"), get("x"), get("v"), get("f"), get("image"));
        if [id, x, v, f, image].iter().any(|p| p.is_null()) {
            return Err(LammpsError(
                "LAMMPS returned no per-atom arrays (no atoms yet?)".into(),
            ));
        }
        // SAFETY: as in `atoms`; the data are copied out at once.
        Ok(unsafe {
            Local {
                id: std::slice::from_raw_parts(id as *const i32, n).to_vec(),
                x: std::slice::from_raw_parts(*(x as *mut *mut f64), 3 * n).to_vec(),
                v: std::slice::from_raw_parts(*(v as *mut *mut f64), 3 * n).to_vec(),
                f: std::slice::from_raw_parts(*(f as *mut *mut f64), 3 * n).to_vec(),
                image: std::slice::from_raw_parts(image as *const i32, n).to_vec(),
            }
        })
    }

    /// `run n pre no post no` with `cb` as the post_force callback of the `fix external` named `fix_id`
    /// (declared `pf/callback 1 1`): called with the timestep and the local atoms at every step of the
    /// run (and at the run's setup). The first error of the callback stops further calls and is
    /// returned after the run.
    pub fn run_with(
        &mut self,
        n: usize,
        fix_id: &str,
        cb: &mut dyn FnMut(i64, &mut Atoms) -> Result<(), String>,
    ) -> R<()> {
        let id = CString::new(fix_id).map_err(|_| LammpsError("NUL in fix id".into()))?;
        let mut ctx = Ctx {
            lmp: self.handle,
            api: &self.api,
            cb,
            error: None,
        };
        let ctx_ptr = &mut ctx as *mut Ctx as *mut c_void;
        let cmd = CString::new(format!("run {n} pre no post no")).expect("no NUL");
        let _in = InLammps::enter();
        // SAFETY: the context outlives the run; it is replaced by the idle context (a static, never
        // dereferenced) before this function returns, so LAMMPS never calls back into a dead frame.
        unsafe {
            (self.api.set_fix_external_callback)(self.handle, id.as_ptr(), trampoline, ctx_ptr);
            (self.api.command)(self.handle, cmd.as_ptr());
            (self.api.set_fix_external_callback)(self.handle, id.as_ptr(), trampoline, idle_ptr());
        }
        if let Some(e) = ctx.error.take() {
            return Err(LammpsError(e));
        }
        if let Some(e) = self.last_error() {
            return Err(LammpsError(format!("LAMMPS: {e} (run {n})")));
        }
        Ok(())
    }
}

impl Drop for Lammps {
    fn drop(&mut self) {
        // SAFETY: the handle is live and closed once.
        unsafe { (self.api.close)(self.handle) };
    }
}

/// The last `n` lines of a log file ("" if unreadable).
pub fn log_tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// The first library of `library` (or the [`DEFAULT_LIBRARIES`]) that loads.
fn load_first(library: Option<&Path>) -> R<(PathBuf, libloading::Library, Api)> {
    let tried: Vec<PathBuf> = match library {
        Some(p) => vec![p.to_path_buf()],
        None => DEFAULT_LIBRARIES.iter().map(PathBuf::from).collect(),
    };
    let mut why = vec![];
    for p in &tried {
        match load(p) {
            Ok((lib, api)) => return Ok((p.clone(), lib, api)),
            Err(e) => why.push(e.0),
        }
    }
    Err(LammpsError(format!(
        "no LAMMPS library could be loaded ({}); {INSTALL_HINT}",
        why.join("; ")
    )))
}

/// Whether the library that [`Lammps::open`] would load was built with the package `name` (e.g.
/// `"OPENMP"`), and its path; asked without starting an instance.
pub fn has_package(library: Option<&Path>, name: &str) -> R<(bool, PathBuf)> {
    let (path, _lib, api) = load_first(library)?;
    let c = CString::new(name).map_err(|_| LammpsError(format!("NUL in package name {name:?}")))?;
    // SAFETY: a plain function of the library taking a valid C string; `_lib` keeps it loaded.
    let yes = unsafe { (api.config_has_package)(c.as_ptr()) } != 0;
    Ok((yes, path))
}

/// Whether a LAMMPS library can be opened (`library` or the defaults): its path, or why not (every file
/// tried, one line).
pub fn available(library: Option<&Path>) -> Result<PathBuf, String> {
    load_first(library).map(|(p, _, _)| p).map_err(|e| e.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_flags_round_trip() {
        for i in [[0, 0, 0], [1, -1, 0], [-3, 7, -2], [511, -512, 100]] {
            assert_eq!(unpack_image(pack_image(i)), i);
        }
    }

    #[test]
    fn a_missing_library_is_one_line_with_the_install_hint() {
        let e = Lammps::open(
            Some(Path::new("/nonexistent/liblammps.so.0")),
            Path::new("/tmp/x"),
        )
        .err()
        .unwrap();
        assert!(e.0.contains("/nonexistent/liblammps.so.0"), "{e}");
        assert!(e.0.contains("apt install liblammps0"), "{e}");
        assert!(!e.0.contains('\n'), "{e}");
    }
}
