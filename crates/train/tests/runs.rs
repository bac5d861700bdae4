//! Whole training runs at 64×128 on the synthetic rooms: the loss falls, and a run resumed from
//! its checkpoint takes exactly the steps the uninterrupted run took.

use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

use burn::prelude::*;
use pano_data::CubeStrip;
use pano_testkit::temp_dir;
use pano_train::config::ExperimentConfig;
use pano_train::reporter::{LoopReport, Reporter};
use pano_train::run::{train, train_with};

fn tiny_config(epochs: usize) -> ExperimentConfig {
    let mut cfg: ExperimentConfig =
        serde_json::from_str(include_str!("../../../configs/synthetic.json")).unwrap();
    cfg.model.backbone = pano_model::Backbone::MobileNetV2;
    cfg.model.fusion = pano_model::FusionKind::Cat;
    cfg.data.synthetic = [12, 2, 2].into();
    cfg.batch_size = 2;
    cfg.epochs = epochs;
    cfg.pictures = 1;
    cfg.optim.lr = 1e-3;
    cfg
}

fn step_losses(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("steps.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[0].parse().unwrap(), c[2].parse().unwrap())
        })
        .collect()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let dest = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &dest)
        } else {
            std::fs::copy(&path, &dest).map(|_| ()).unwrap()
        }
    }
}

/// What a run reported, in order: `line TEXT` for its lines, and for each loop, when it
/// finished, `LABEL: DONE/LEN MSG` (lines inside a loop are left out).
#[derive(Default)]
struct Recorder(Rc<RefCell<Vec<String>>>);

struct LoopRecorder {
    events: Rc<RefCell<Vec<String>>>,
    label: String,
    len: u64,
    done: u64,
}

impl Reporter for Recorder {
    fn line(&self, text: &str) {
        self.0.borrow_mut().push(format!("line {text}"));
    }

    fn progress(&self, label: &str, len: u64) -> Box<dyn LoopReport> {
        Box::new(LoopRecorder {
            events: self.0.clone(),
            label: label.into(),
            len,
            done: 0,
        })
    }
}

impl LoopReport for LoopRecorder {
    fn inc(&mut self, _: &str) {
        self.done += 1;
    }

    fn line(&self, _: &str) {}

    fn finish(self: Box<Self>, msg: &str) {
        let event = format!("{}: {}/{} {msg}", self.label, self.done, self.len);
        self.events.borrow_mut().push(event);
    }
}

/// The training loss an `epoch N: train loss X, ...` line reports.
fn reported_loss(line: &str) -> f64 {
    let rest = line.split("train loss ").nth(1).expect("a train loss");
    rest.split(',').next().unwrap().parse().unwrap()
}

/// In `resumed`, what a crash after `full`'s epoch-1 checkpoint leaves: the config, that
/// checkpoint, and the first `rows` rows of each of `logs` (rows past the checkpoint's step
/// must be discarded on resume).
fn crashed_after_epoch_1(full: &Path, resumed: &Path, logs: &[&str], rows: usize) {
    std::fs::create_dir_all(resumed.join("checkpoints")).unwrap();
    std::fs::copy(full.join("config.json"), resumed.join("config.json")).unwrap();
    copy_dir(
        &full.join("checkpoints/epoch-0001"),
        &resumed.join("checkpoints/epoch-0001"),
    );
    std::fs::write(resumed.join("checkpoints/latest"), "epoch-0001").unwrap();
    for log in logs {
        let text = std::fs::read_to_string(full.join(log)).unwrap();
        let kept: Vec<&str> = text.lines().take(1 + rows).collect();
        std::fs::write(resumed.join(log), kept.join("\n") + "\n").unwrap();
    }
}

#[test]
fn loss_falls_and_resume_continues_exactly() {
    let device = Device::flex();
    let full_tmp = temp_dir("train-run");
    let full = full_tmp.path().join("full");
    let report = Recorder::default();
    let devices = std::slice::from_ref(&device);
    let summary = train_with(
        &tiny_config(2),
        &full,
        false,
        devices,
        CubeStrip::default(),
        &report,
    )
    .unwrap();
    let losses = step_losses(&full);
    assert_eq!(losses.len(), 12, "6 steps per epoch, 2 epochs");
    let first: f64 = losses[..3].iter().map(|l| l.1).sum();
    let last: f64 = losses[9..].iter().map(|l| l.1).sum();
    assert!(last < first, "loss did not fall: {losses:?}");
    assert!(summary.initial.is_some() && summary.last.abs_rel.is_finite());
    // What the run reported: the header, then each validation and epoch with its result line.
    let events = report.0.borrow();
    assert!(
        events[0].starts_with("line pano train  UniFuse mobilenetv2 (cat fusion), 64×128"),
        "{events:#?}"
    );
    let shape: Vec<&str> = events
        .iter()
        .map(|e| e.split([':', ',']).next().unwrap())
        .collect();
    let want = [
        "line pano train  UniFuse mobilenetv2 (cat fusion)",
        "eval",
        "line epoch 0",
        "epoch 1/2",
        "eval",
        "line epoch 1",
        "epoch 2/2",
        "eval",
        "line epoch 2",
    ];
    assert_eq!(shape, want, "{events:#?}");
    assert!(
        events[3].starts_with("epoch 1/2: 6/6 mean loss"),
        "{}",
        events[3]
    );
    assert!(events[1].starts_with("eval: 1/1 2 images"), "{}", events[1]);
    for (line, steps) in [(&events[5], &losses[..6]), (&events[8], &losses[6..])] {
        let mean = steps.iter().map(|l| l.1).sum::<f64>() / 6.0;
        assert!(
            (reported_loss(line) - mean).abs() < 2e-4,
            "{line}: mean {mean}"
        );
    }
    drop(events);

    // Interrupt after epoch 1: keep what a crash after that checkpoint leaves (the config, the
    // checkpoint, and step rows up to some later step that must be discarded).
    let resumed_tmp = temp_dir("train-run");
    let resumed = resumed_tmp.path().join("resumed");
    crashed_after_epoch_1(&full, &resumed, &["steps.csv"], 8);

    let err = train(
        &tiny_config(2),
        &resumed,
        false,
        std::slice::from_ref(&device),
    )
    .unwrap_err();
    assert!(err.to_string().contains("--resume"), "{err}");
    train(
        &tiny_config(2),
        &resumed,
        true,
        std::slice::from_ref(&device),
    )
    .unwrap();
    let again = step_losses(&resumed);
    assert_eq!(again.len(), 12);
    for ((s0, l0), (s1, l1)) in losses.iter().zip(&again) {
        assert_eq!(s0, s1);
        assert!(
            (l0 - l1).abs() < 1e-5,
            "step {s0}: {l0} uninterrupted vs {l1} resumed"
        );
    }
}

/// A run whose second epoch's learning rate (1e30) blows the weights up after one step.
fn diverging_config() -> ExperimentConfig {
    let mut cfg = tiny_config(2);
    cfg.keep_checkpoints = 1;
    cfg.optim.schedule = pano_train::optim::Schedule::Step {
        every: 1,
        gamma: 1e33,
    };
    cfg
}

/// Whether `best/model.bpk` of a run loads and is finite.
fn best_is_finite(run: &Path) -> bool {
    let (_, best) =
        pano_model::weights::load_net(&run.join("best/model.bpk"), &Device::flex()).unwrap();
    pano_model::finite::module_is_finite(&best)
}

#[test]
fn divergence_stops_the_run_and_keeps_the_last_finite_model() {
    let device = Device::flex();
    let run_tmp = temp_dir("train-run");
    let run = run_tmp.path().join("diverge");
    let err = train(
        &diverging_config(),
        &run,
        false,
        std::slice::from_ref(&device),
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, pano_train::TrainError::Diverged { epoch: 2, .. }),
        "{msg}"
    );
    assert!(
        msg.contains("epoch 2, batch") && msg.contains("not finite"),
        "{msg}"
    );
    // Epoch 1's checkpoint (the only one kept) and best model survive, and are finite.
    let ckpt = pano_train::checkpoint::latest_checkpoint(&run, &pano_train::reporter::Quiet)
        .unwrap()
        .unwrap();
    assert!(ckpt.ends_with("epoch-0001"), "{}", ckpt.display());
    assert!(best_is_finite(&run));
}

#[test]
fn skipping_non_finite_steps_counts_them_and_never_saves_a_nan_model() {
    let device = Device::flex();
    let run_tmp = temp_dir("train-run");
    let run = run_tmp.path().join("diverge-skip");
    let mut cfg = diverging_config();
    cfg.skip_nonfinite = true;
    let err = train(&cfg, &run, false, std::slice::from_ref(&device)).unwrap_err();
    assert!(
        matches!(err, pano_train::TrainError::NonFiniteModel { epoch: 2, .. }),
        "{err}"
    );
    // Epoch 2 took one step at lr 1e30 and skipped the other five as non-finite.
    let epochs = std::fs::read_to_string(run.join("epochs.csv")).unwrap();
    let row2 = epochs
        .lines()
        .find(|l| l.starts_with("2,"))
        .expect("row of epoch 2");
    assert!(row2.ends_with(",5"), "{row2}");
    assert_eq!(
        step_losses(&run).len(),
        7,
        "6 steps in epoch 1, 1 in epoch 2"
    );
    assert!(best_is_finite(&run));
    let ckpt = pano_train::checkpoint::latest_checkpoint(&run, &pano_train::reporter::Quiet)
        .unwrap()
        .unwrap();
    assert!(ckpt.ends_with("epoch-0001"), "{}", ckpt.display());
}

#[test]
fn resume_applies_safe_changes_refuses_the_others_and_does_not_reread_pretrained() {
    let device = Device::flex();
    let run_tmp = temp_dir("train-run");
    let run = run_tmp.path().join("resume-rules");
    train(&tiny_config(1), &run, false, std::slice::from_ref(&device)).unwrap();
    let steps = std::fs::read(run.join("steps.csv")).unwrap();
    let config = std::fs::read(run.join("config.json")).unwrap();

    // Finished: resuming without more epochs says how to extend it.
    let err = train(&tiny_config(1), &run, true, std::slice::from_ref(&device)).unwrap_err();
    assert!(err.to_string().contains("--epochs"), "{err}");
    // Changes of meaning are refused, naming each field, and nothing is written.
    let mut changed = tiny_config(2);
    changed.optim.lr = 5e-4;
    changed.seed = 7;
    changed.model.height = 96;
    changed.model.width = 192;
    let err = train(&changed, &run, true, std::slice::from_ref(&device))
        .unwrap_err()
        .to_string();
    for field in ["optim.lr", "seed", "model.height", "model.width"] {
        assert!(err.contains(field), "{field} not named: {err}");
    }
    assert!(!err.contains("epochs"), "{err}");
    assert_eq!(std::fs::read(run.join("steps.csv")).unwrap(), steps);
    assert_eq!(std::fs::read(run.join("config.json")).unwrap(), config);

    // More epochs, other workers, and a pretrained file that is not there any more: it goes on.
    let mut more = tiny_config(2);
    more.data.workers = 1;
    more.pretrained = Some(run.join("moved-away.pth"));
    train(&more, &run, true, std::slice::from_ref(&device)).unwrap();
    assert_eq!(step_losses(&run).len(), 12);
    let saved = ExperimentConfig::load(&run.join("config.json")).unwrap();
    assert_eq!(
        (saved.epochs, saved.data.workers, saved.pretrained),
        (2, 1, None)
    );
}

#[test]
fn a_failed_start_is_retryable_and_a_held_folder_is_refused() {
    let device = Device::flex();
    let run_tmp = temp_dir("train-run");
    let run = run_tmp.path().join("retry");
    let mut too_big = tiny_config(1);
    too_big.batch_size = 100;
    let err = train(&too_big, &run, false, std::slice::from_ref(&device)).unwrap_err();
    assert!(err.to_string().contains("batch_size"), "{err}");
    assert!(!run.exists(), "a failed start left its run folder");
    // A start that died in its first epoch (config and logs, no checkpoint) is taken over.
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("config.json"), "{}").unwrap();
    std::fs::write(run.join("steps.csv"), "step,epoch,loss,lr\n1,1,9.0,1e-3\n").unwrap();
    let err = train(&tiny_config(1), &run, true, std::slice::from_ref(&device)).unwrap_err();
    assert!(err.to_string().contains("config.json"), "{err}");
    let lock = pano_train::checkpoint::RunLock::claim(&run).unwrap();
    let err = train(&tiny_config(1), &run, false, std::slice::from_ref(&device)).unwrap_err();
    let pid = std::process::id().to_string();
    assert!(
        err.to_string().contains("another pano process") && err.to_string().contains(&pid),
        "{err}"
    );
    drop(lock);
    train(&tiny_config(1), &run, false, std::slice::from_ref(&device)).unwrap();
    assert_eq!(step_losses(&run).len(), 6, "the failed start's row is gone");
}

/// A run whose first checkpoint write failed (killed or out of disk after `best/` was written):
/// what it leaves is a failed start, which `--resume` refuses saying what to do, and a fresh
/// start takes over, removing the leftovers, to the same run.
#[test]
fn a_start_that_failed_writing_its_first_checkpoint_is_taken_over() {
    let device = Device::flex();
    let run_tmp = temp_dir("train-run");
    let run = run_tmp.path().join("first-checkpoint");
    train(&tiny_config(1), &run, false, std::slice::from_ref(&device)).unwrap();
    let steps = std::fs::read(run.join("steps.csv")).unwrap();
    // What the failed write leaves: no complete checkpoint, a partial one, a writer's temporary
    // file of a process that has ended (no process has an id this large).
    let ckpts = run.join("checkpoints");
    std::fs::remove_dir_all(&ckpts).unwrap();
    std::fs::create_dir_all(ckpts.join(".epoch-0001.tmp")).unwrap();
    std::fs::write(
        ckpts.join(".epoch-0001.tmp/.model.4000000000.tmp.bpk"),
        b"half",
    )
    .unwrap();
    let stale = run.join(".steps.4000000000.tmp.csv");
    std::fs::write(&stale, b"step,epoch\n").unwrap();
    assert!(run.join("best/model.bpk").exists());

    let err = train(&tiny_config(1), &run, true, std::slice::from_ref(&device)).unwrap_err();
    assert!(
        matches!(err, pano_train::TrainError::NoCheckpoint { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("without --resume"), "{err}");
    assert!(!ckpts.join(".epoch-0001.tmp").exists() && !stale.exists());
    train(&tiny_config(1), &run, false, std::slice::from_ref(&device)).unwrap();
    assert_eq!(std::fs::read(run.join("steps.csv")).unwrap(), steps);
    assert!(ckpts.join("epoch-0001/state.json").is_file());
}

/// Data parallelism: five Adam steps with each batch split across two devices give the losses
/// of the unsplit batch within 1e-4 (relative). Each batch is two samples repeated (`[x, y, x,
/// y]`), so both shards have the whole batch's BatchNorm statistics and only the split, the
/// threshold and count of the sharded BerHu, the replicas and the gradient reduction are under
/// test (BatchNorm normalises each shard on its own, as PyTorch's DataParallel does). Burn has
/// one flex device, so the two devices are the same one, each shard on its own thread.
#[test]
fn two_devices_take_the_steps_of_one() {
    use pano_data::Split;
    use pano_train::loaders::loader;
    use pano_train::shard::ShardedLoss;
    use pano_train::start::init_net;
    let mut cfg = tiny_config(1);
    // The reference's rate: at tiny_config's 1e-3, Adam's ±lr first steps on gradients that
    // are rounding noise make a 64×128 MobileNetV2 chaotic within 3 steps (differences of 1e-7
    // at step 2 grew to 5e-3 by step 5 between the two summation orders).
    cfg.optim.lr = 1e-4;
    let device = Device::flex().autodiff();
    let batches: Vec<_> = loader(&cfg, Split::Train, &device, pano_data::CubeStrip::default())
        .unwrap()
        .epoch(1)
        .take(5)
        .map(|b| {
            let b = b.unwrap();
            let twice = |t: &Tensor<4>| Tensor::cat(vec![t.clone(), t.clone()], 0);
            let host = pano_data::HostBatch {
                size: b.host.size,
                rgb: [b.host.rgb.clone(), b.host.rgb.clone()].concat(),
                depth: [b.host.depth.clone(), b.host.depth.clone()].concat(),
                mask: [b.host.mask.clone(), b.host.mask.clone()].concat(),
            };
            let targets = b.targets.as_ref().map(|t| pano_data::Targets {
                depth: twice(&t.depth),
                mask: twice(&t.mask),
            });
            pano_data::Batch {
                equi: twice(&b.equi),
                cube: twice(&b.cube),
                targets,
                indices: [b.indices.clone(), b.indices].concat(),
                host,
            }
        })
        .collect();
    let losses = |devices: &[Device]| {
        let mut net = init_net(&cfg, &device).unwrap();
        let mut optim = cfg.optim.init();
        let mut out = Vec::new();
        for batch in &batches {
            let loss = ShardedLoss::new(&net, batch, devices).unwrap();
            out.push(loss.value());
            let grads = loss.grads(&net);
            net = optim.step(cfg.optim.lr, net, grads);
        }
        out
    };
    let one = losses(std::slice::from_ref(&device));
    let two = losses(&[device.clone(), device.clone()]);
    eprintln!("losses on one device {one:?}, on two {two:?}");
    assert_eq!(one.len(), 5);
    for (a, b) in one.iter().zip(&two) {
        assert!(
            (a - b).abs() <= 1e-4 * a.abs(),
            "one device {one:?}, two {two:?}"
        );
    }
}

fn loss_parts(run: &Path) -> Vec<(u64, f64, f64)> {
    std::fs::read_to_string(run.join("loss_parts.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (c[0] as u64, c[1], c[2])
        })
        .collect()
}

/// A run with pseudo-labels mixed in (one per batch of two): every step logs both parts, the
/// step's loss is BerHu + weight · SSI, and a run resumed from its epoch-1 checkpoint takes
/// the uninterrupted run's steps, pseudo-labelled panoramas and their augmentation included.
#[test]
fn pseudo_labels_mix_into_every_step_and_resume_exactly() {
    let device = Device::flex();
    let labels_tmp = temp_dir("train-run");
    pano_data::pseudo::synthetic::write_synthetic_pseudo(labels_tmp.path(), 9, 500, 5, 64, false)
        .unwrap();
    let mut cfg = tiny_config(2);
    cfg.data.pseudo = Some(pano_train::config::PseudoConfig {
        folder: labels_tmp.path().to_path_buf(),
        ratio: 0.5,
        weight: 0.5,
    });
    let tmp = temp_dir("train-run");
    let full = tmp.path().join("full");
    train(&cfg, &full, false, std::slice::from_ref(&device)).unwrap();
    let (steps, parts) = (step_losses(&full), loss_parts(&full));
    assert_eq!(parts.len(), 12, "6 steps per epoch, 2 epochs");
    for ((s, loss), (s2, sup, pseudo)) in steps.iter().zip(&parts) {
        assert_eq!(s, s2);
        assert!(pseudo.is_finite() && *pseudo > 0.0, "step {s}: {pseudo}");
        assert!(
            (loss - (sup + 0.5 * pseudo)).abs() < 1e-4,
            "step {s}: {loss} vs {sup} + 0.5·{pseudo}"
        );
    }
    let resumed = tmp.path().join("resumed");
    crashed_after_epoch_1(&full, &resumed, &["steps.csv", "loss_parts.csv"], 9);
    train(&cfg, &resumed, true, std::slice::from_ref(&device)).unwrap();
    let again = loss_parts(&resumed);
    assert_eq!(again.len(), 12);
    for (a, b) in parts.iter().zip(&again) {
        assert!(
            a.0 == b.0 && (a.1 - b.1).abs() < 1e-5 && (a.2 - b.2).abs() < 1e-5,
            "uninterrupted {a:?} vs resumed {b:?}"
        );
    }
    // Two devices are refused with a pseudo-label folder, naming the field.
    let err = train(
        &cfg,
        &tmp.path().join("two"),
        false,
        &[device.clone(), device],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("data.pseudo"), "{err}");
}

/// Pseudo-labelled batches are augmented by draws of (seed, epoch, batch) alone: the same batch
/// twice is the same; against the batch without augmentation each panorama's labels are only
/// moved (a turn or mirror of the faces: the same values, as many valid pixels), while the
/// image and where the labels lie change.
#[test]
fn pseudo_batches_are_augmented_repeatably_with_labels_moved_not_resampled() {
    use pano_data::Augment;
    use pano_train::distill::PseudoFeed;
    let device = Device::flex();
    let dir = temp_dir("train-pseudo");
    pano_data::pseudo::synthetic::write_synthetic_pseudo(dir.path(), 9, 500, 8, 32, false).unwrap();
    let cfg = pano_train::config::PseudoConfig {
        folder: dir.path().to_path_buf(),
        ratio: 1.0,
        weight: 1.0,
    };
    let feed = |aug| PseudoFeed::open(&cfg, (32, 4), 3, aug, &device).unwrap();
    let (plain, augmented) = (feed(Augment::NONE), feed(Augment::ALL));
    let values = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
    let (mut moved, mut jittered) = (0, 0);
    for (epoch, k) in [(1, 0), (2, 1), (3, 0)] {
        let (a, b) = (
            augmented.batch(epoch, k).unwrap(),
            augmented.batch(epoch, k).unwrap(),
        );
        assert_eq!(
            values(a.equi.clone()),
            values(b.equi),
            "epoch {epoch} batch {k}"
        );
        assert_eq!(values(a.disparity.clone()), values(b.disparity));
        let p = plain.batch(epoch, k).unwrap();
        let (ad, pd) = (values(a.disparity), values(p.disparity));
        let (av, pv) = (values(a.valid), values(p.valid));
        let per = ad.len() / 4;
        for j in 0..4 {
            let sorted = |v: &[f32]| {
                let mut v = v[j * per..(j + 1) * per].to_vec();
                v.sort_by(f32::total_cmp);
                v
            };
            assert_eq!(
                sorted(&ad),
                sorted(&pd),
                "epoch {epoch} batch {k} panorama {j}"
            );
            assert_eq!(sorted(&av), sorted(&pv));
            moved += usize::from(ad[j * per..(j + 1) * per] != pd[j * per..(j + 1) * per]);
        }
        jittered += usize::from(values(a.equi) != values(p.equi));
    }
    assert!(moved >= 6, "{moved} of 12 panoramas had their labels moved");
    assert_eq!(jittered, 3, "every augmented batch differs in its images");
}
