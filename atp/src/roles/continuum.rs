//! The `continuum` role: the particle body, whatever its model ([`ContinuumModel`]: the 1D bar, the
//! plane-strain plate). One particle step n (DESIGN §6): `correction(n)` overwrites the projected
//! coefficients and sets the atomistic force, a_n = M⁻¹(f_int + f_atoms) under the essential boundaries,
//! `coarse(n)` = (d_n, v_n, a_n) (+ temperatures) of the coarse set goes out, central-difference advance,
//! then the model's own sub-cycled work (conduction).

use super::{msg, put, snapshot_due, snapshot_msg, snapshot_state, PResult};
use bus::{Outgoing, Participant};
use continuum::integrate::{advance, ContinuumState};
use continuum::ParticleSet;
use schemas::{
    decode, Coarse, Correction, Envelope, KernelKind, Role, SetupBridge, SetupContinuum, Topic,
};

/// A particle model the continuum role integrates. Arrays are flat, `dim` values per particle.
pub trait ContinuumModel: Send {
    /// Spatial dimension of the particles' coefficients.
    fn dim(&self) -> usize;
    /// The particles (positions and supports for `setup/continuum`).
    fn particles(&self) -> &ParticleSet;
    /// The initial state (at rest, with the model's initial displacement).
    fn initial_state(&self) -> ContinuumState;
    /// a = M⁻¹(f_int(d) + f_ext) at particle step `n` (Δt = `dt`), into `a`.
    fn accelerations(
        &mut self,
        d: &[f64],
        f_ext: &[f64],
        dt: f64,
        n: u64,
        a: &mut Vec<f64>,
    ) -> PResult<()>;
    /// Velocity 0 on the constrained dofs of a start from rest.
    fn start(&self, _v_half: &mut [f64]) {}
    /// Essential boundaries on a and v_{n+½} at time `t` (Δt = `dt`).
    fn constrain(&self, _a: &mut [f64], _v_half: &[f64], _t: f64, _dt: f64) {}
    /// Per-particle temperatures for `coarse` (None: the model has no heat).
    fn temperatures(&self) -> Option<Vec<f64>> {
        None
    }
    /// (kinetic energy at velocities `vn`, strain energy at `d`), energy.
    fn energies(&self, d: &[f64], vn: &[f64]) -> PResult<(f64, f64)>;
    /// Work after the advance over one particle step (conduction).
    fn after_step(&mut self, _dt: f64) {}
    /// The model's own dynamic state for a snapshot (integration points), its encoding; empty: none.
    fn save_state(&self) -> PResult<Vec<u8>> {
        Ok(vec![])
    }
    /// Continues from [`ContinuumModel::save_state`] of a model built from the same scene.
    fn restore_state(&mut self, state: &[u8]) -> PResult<()> {
        if state.is_empty() {
            Ok(())
        } else {
            Err("snapshot: this continuum model keeps no state of its own".into())
        }
    }
}

/// What a continuum snapshot holds: the step, the coefficients, the atomistic force and the model's own
/// state. The particles, quadrature and tables are rebuilt from the scene; `setup/bridge` is handled
/// again from the recording.
#[derive(serde::Serialize, serde::Deserialize)]
struct ContinuumSnapshot {
    next: u64,
    d: Vec<f64>,
    v_half: Vec<f64>,
    a: Vec<f64>,
    f_ext: Vec<f64>,
    model: Vec<u8>,
}

/// The `continuum` process.
pub struct ContinuumRole {
    run_id: String,
    units: schemas::Units,
    model: Box<dyn ContinuumModel>,
    state: ContinuumState,
    f_ext: Vec<f64>,
    setup: Option<SetupBridge>,
    dt: f64,
    steps: u64,
    next: u64,
    done: bool,
    snapshot_every: u64,
}

impl ContinuumRole {
    /// The role over `model`, at its initial state.
    pub fn new(
        model: Box<dyn ContinuumModel>,
        units: schemas::Units,
        dt: f64,
        steps: u64,
        run_id: &str,
    ) -> ContinuumRole {
        let state = model.initial_state();
        ContinuumRole {
            run_id: run_id.into(),
            units,
            f_ext: vec![0.0; state.d.len()],
            state,
            model,
            setup: None,
            dt,
            steps,
            next: 0,
            done: false,
            snapshot_every: 0,
        }
    }

    /// Publishes a snapshot every `every` particle steps (0: none).
    pub fn with_snapshots(mut self, every: u64) -> Self {
        self.snapshot_every = every;
        self
    }

    fn snapshot(&self, n: u64) -> PResult<Outgoing> {
        let s = ContinuumSnapshot {
            next: self.next,
            d: self.state.d.clone(),
            v_half: self.state.v_half.clone(),
            a: self.state.a.clone(),
            f_ext: self.f_ext.clone(),
            model: self.model.save_state()?,
        };
        snapshot_msg(
            Role::Continuum,
            &self.run_id,
            n,
            n as f64 * self.dt,
            Topic::Correction,
            &s,
        )
    }

    fn correction(&mut self, c: Correction) -> PResult<Vec<Outgoing>> {
        let s = self
            .setup
            .as_ref()
            .ok_or("correction before setup/bridge")?;
        let dim = self.model.dim();
        let (np, nf) = (s.projected_set.len(), s.force_set.len());
        if c.d.len() != dim * np || c.v.len() != dim * np || c.force.len() != dim * nf {
            return Err("correction: array lengths do not match setup/bridge".into());
        }
        for (k, &i) in s.projected_set.iter().enumerate() {
            let i = i as usize;
            for d in 0..dim {
                self.state.d[dim * i + d] = c.d[dim * k + d];
            }
        }
        self.f_ext.iter_mut().for_each(|f| *f = 0.0);
        for (k, &i) in s.force_set.iter().enumerate() {
            let i = i as usize;
            for d in 0..dim {
                self.f_ext[dim * i + d] = c.force[dim * k + d];
            }
        }
        let (dt, n) = (self.dt, self.next);
        let half = 0.5 * dt;
        let mut a = std::mem::take(&mut self.state.a);
        self.model
            .accelerations(&self.state.d, &self.f_ext, dt, n, &mut a)?;
        if n == 0 {
            // Start from rest: v_{−½} = v_0 − ½Δt a_0 with v_0 = 0.
            for (v, ak) in self.state.v_half.iter_mut().zip(&a) {
                *v = -half * ak;
            }
            self.model.start(&mut self.state.v_half);
        }
        self.model
            .constrain(&mut a, &self.state.v_half, n as f64 * dt + half, dt);
        for (k, &i) in s.projected_set.iter().enumerate() {
            let i = i as usize;
            for d in 0..dim {
                self.state.v_half[dim * i + d] = c.v[dim * k + d] - half * a[dim * i + d];
            }
        }
        self.state.a = a;
        if n == self.steps {
            self.done = true;
            return Ok(vec![]);
        }
        let vn: Vec<f64> = self
            .state
            .v_half
            .iter()
            .zip(&self.state.a)
            .map(|(v, a)| v + half * a)
            .collect();
        let pick = |x: &[f64]| -> Vec<f64> {
            s.coarse_set
                .iter()
                .flat_map(|&i| (0..dim).map(move |d| x[dim * i as usize + d]))
                .collect()
        };
        let temperature = match self.model.temperatures() {
            Some(t) => s.coarse_set.iter().map(|&i| t[i as usize]).collect(),
            None => vec![],
        };
        let (kinetic, strain) = self.model.energies(&self.state.d, &vn)?;
        let body = Coarse {
            d: pick(&self.state.d),
            v: pick(&vn),
            a: pick(&self.state.a),
            temperature,
            heat_flux: vec![],
            kinetic,
            strain,
        };
        let out = msg(
            Topic::Coarse,
            &self.run_id,
            Role::Continuum,
            n,
            n as f64 * dt,
            &body,
        )?;
        advance(&mut self.state, dt);
        self.model.after_step(dt);
        self.next += 1;
        if snapshot_due(self.snapshot_every, n) {
            return Ok(vec![out, self.snapshot(n)?]);
        }
        Ok(vec![out])
    }
}

impl Participant for ContinuumRole {
    fn role(&self) -> Role {
        Role::Continuum
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        Some(vec![Topic::SetupBridge, Topic::Correction])
    }
    fn outputs(&self) -> Vec<Topic> {
        super::outputs_with_snapshots(Role::Continuum, self.snapshot_every)
    }
    fn start(&mut self) -> PResult<Vec<Outgoing>> {
        let p = self.model.particles();
        let body = SetupContinuum {
            units: self.units,
            dim: self.model.dim() as u8,
            x: p.x.clone(),
            support: p.support.clone(),
            kernel: KernelKind::CubicBSpline,
            dt: self.dt,
            steps: self.steps,
        };
        Ok(vec![msg(
            Topic::SetupContinuum,
            &self.run_id,
            Role::Continuum,
            0,
            0.0,
            &body,
        )?])
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> PResult<Vec<Outgoing>> {
        match topic {
            Topic::SetupBridge => {
                let (_, s): (Envelope, SetupBridge) = decode(topic, &self.run_id, bytes)?;
                let n = self.model.particles().len() as u32;
                if let Some(bad) = s
                    .projected_set
                    .iter()
                    .chain(&s.force_set)
                    .chain(&s.coarse_set)
                    .find(|&&i| i >= n)
                {
                    return Err(
                        format!("setup/bridge names particle {bad}, the body has {n}").into(),
                    );
                }
                self.setup = Some(s);
                Ok(vec![])
            }
            Topic::Correction => {
                let (env, c): (Envelope, Correction) = decode(topic, &self.run_id, bytes)?;
                if env.step != self.next {
                    return Err(format!(
                        "correction for step {} while at step {}",
                        env.step, self.next
                    )
                    .into());
                }
                self.correction(c)
            }
            other => Err(format!("continuum does not take {other}").into()),
        }
    }
    fn finished(&self) -> bool {
        self.done
    }
    fn steps_done(&self) -> u64 {
        self.next
    }
    fn restore(&mut self, bytes: &[u8]) -> PResult<()> {
        let s: ContinuumSnapshot = snapshot_state(Role::Continuum, &self.run_id, bytes)?;
        if s.next == 0 || s.next > self.steps {
            return Err(format!("snapshot: step {} of a {}-step run", s.next, self.steps).into());
        }
        put("d", &mut self.state.d, &s.d)?;
        put("v_half", &mut self.state.v_half, &s.v_half)?;
        put("a", &mut self.state.a, &s.a)?;
        put("f_ext", &mut self.f_ext, &s.f_ext)?;
        self.model.restore_state(&s.model)?;
        self.next = s.next;
        Ok(())
    }
}
