//! The trainer's interface to periodic evaluation (the error-against-run-time record the user
//! asked for): the trainer says when it could evaluate and hands over the current model; what
//! is measured (PSNR, mask IoU, Chamfer, pose errors) and where it is written belongs to the
//! implementor (`eval::periodic::PeriodicEval` writes RUN/eval.csv and RUN/eval.png). Training
//! does not depend on evaluation: data flows from the trainer to the evaluator only.

use crate::camera::Pose;
use crate::error::Result;
use crate::field::model::IdrModel;

/// Periodic evaluation during training.
pub trait Evaluation {
    /// Whether an evaluation after `step` at `seconds` of training (all sessions) would run;
    /// `last`: the run is ending.
    fn is_due(&self, step: usize, seconds: f64, last: bool) -> bool;

    /// The run starts, or resumes from a checkpoint, at `step` and `seconds`: anything
    /// recorded after it belongs to an interval the run lost and will train again.
    fn start(&mut self, step: usize, seconds: f64) -> Result<()> {
        let _ = (step, seconds);
        Ok(())
    }

    /// Evaluates `model` after `step` at `seconds`; `poses`: the refined poses of all views when
    /// cameras are trained; `last`: the run's final evaluation.
    fn evaluate(
        &mut self,
        model: &IdrModel,
        poses: Option<&[Pose]>,
        step: usize,
        seconds: f64,
        last: bool,
    ) -> Result<()>;

    /// The latest figures in a few words, for the progress bar (e.g. `PSNR 24.1 dB, IoU 0.98,
    /// Chamfer 2.1e-3 at step 1500`); `None` before the first evaluation.
    fn summary(&self) -> Option<String> {
        None
    }

    /// After the run's last evaluation.
    fn finish(&mut self) -> Result<()>;
}
