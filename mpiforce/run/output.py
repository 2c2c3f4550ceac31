"""The output's lock and the checks before a run: may it start, resume, or is it done already?"""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from ..store import Checkpoint, check_writable, checkpoint_dir, file_fingerprint, identity_text, read_status
from ..store import OutputLock
from ..store import verify_digest

__all__ = ["OutputLock", "create_checkpoint", "prepare_output"]


# The keys a resumed run may change to run the same chains further, bit for bit as if asked from the start.
EXTENDING = ("sampler.sweeps", "sampler.target_G_err", "sampler.max_sweeps")


def extension_refused(differ: dict) -> str | None:
    """Why the changes ``{key: (old, new)}`` do not run the same chains further, or None if they do.

    A run of fixed length may ask more ``sampler.sweeps``; a target run a
    smaller ``target_G_err`` or a larger ``max_sweeps`` (its rounds, of
    ``sweeps`` each, stay the same).  Anything else is another run.
    """
    others = [k for k in differ if k not in EXTENDING]
    if others or not differ:
        return None if not differ else "they are not an extension"
    old = {k: v[0] for k, v in differ.items()}
    new = {k: v[1] for k, v in differ.items()}
    target = differ.get("sampler.target_G_err")
    if target is not None and (target[0] is None) != (target[1] is None):
        return "a run of fixed length and a target run are different runs"
    if "sampler.target_G_err" not in differ and "sampler.max_sweeps" not in differ:
        return None if new["sampler.sweeps"] > old["sampler.sweeps"] else "only more sampler.sweeps extend a run"
    if "sampler.sweeps" in differ:
        return "a target run's sampler.sweeps is its round length; keep it to extend the run"
    smaller = "sampler.target_G_err" not in differ or new["sampler.target_G_err"] <= old["sampler.target_G_err"]
    larger = "sampler.max_sweeps" not in differ or new["sampler.max_sweeps"] >= old["sampler.max_sweeps"]
    return None if smaller and larger else "a target run extends with a smaller target_G_err or a larger max_sweeps"


def _value(v) -> str:
    from ..scene import toml_value
    return "unset" if v is None else toml_value(v)


def mismatch_message(what: str, differ: dict, resume_command=None, verb="resume it", extendable: bool = True) -> str:
    """``what`` belongs to another scene: every key that differs, old against new, and the command that resumes.

    ``resume_command(restore)`` (from the command line) gives that command
    with the old values of the keys in ``restore``: every key that differs,
    except, where the run can still be extended (``extendable``: its chains'
    checkpoint is there), changes that alone would extend it (more
    ``sampler.sweeps``), which the command keeps and the message names.
    ``--force`` is named only as the way to discard.  A key added later
    (:data:`~mpiforce.scene.LATER_KEYS`) that the older run did not record
    had that key's earlier value, and is named with it.
    """
    from ..scene import LATER_KEYS
    differ = {k: (LATER_KEYS[k] if old is None and k in LATER_KEYS else old, new) for k, (old, new) in differ.items()}
    listed = ", ".join(f"{k} = {_value(old)} there, {_value(new)} here" for k, (old, new) in differ.items())
    # Changes that alone would extend the run (more sweeps) are kept: only the others are set back.
    extending = {k: v for k, v in differ.items() if k in EXTENDING}
    kept = extending if (extendable and extending and len(extending) < len(differ)
                         and extension_refused(extending) is None) else {}
    restore = {k: v for k, v in differ.items() if k not in kept}
    if resume_command is not None:
        how = resume_command(restore)
    else:
        how = "set " + ", ".join(f"{k} = {_value(old)}" for k, (old, _) in restore.items()) + " and --resume"
    if kept:
        how += " (with " + ", ".join(f"{k} = {_value(new)}" for k, (_, new) in kept.items()) + ", which extends it)"
    why = extension_refused(differ) if set(differ) & set(EXTENDING) and not kept else None
    note = (f" (not an extension: {why}; only a larger sampler.sweeps, a smaller sampler.target_G_err or a larger "
            "sampler.max_sweeps continue the same chains)") if why else ""
    return (f"{what} belongs to another scene: it differs in {listed}{note}; to {verb}: {how}; "
            "to discard it and start over: the same command with --force in place of --resume")


def _output_scene(existing) -> dict | None:
    """The scene values of an existing output's identity, or None if it has none readable."""
    import json
    try:
        scene = json.loads(existing.get("identity") or "").get("scene")
    except (ValueError, AttributeError):
        return None
    return scene if isinstance(scene, dict) else None


def prepare_output(plan, force: bool, resume: bool, lock: OutputLock, resume_command=None) -> str:
    """Rank 0: lock, check the output and the checkpoint.

    ``--resume`` acts only on an output of the same scene: it continues a
    checkpoint of this scene, or finds the output finished, or (the
    checkpoint lost) starts the same scene over from its seeds; or it
    extends a run (:func:`extension_refused`: more sweeps, a smaller target)
    from its checkpoint, which a finished run keeps.  An output or
    checkpoint of another scene is refused, with every key that differs and
    the command that resumes it (``resume_command``, given the differences),
    unless ``force`` discards it.  A resumed checkpoint may replace the
    output its run was started over (with ``--force``), or, extending, the
    output of the run it extends, and nothing else.

    Returns
    -------
    str
        ``"fresh"`` (the caller creates the new checkpoint once the ensembles
        are built), ``"resume"``, ``"extend"`` (resume, the same chains run
        further) or ``"complete"`` (the output is finished and belongs to
        this scene).
    """
    out_path = plan.output.path
    if Path(out_path).is_dir():
        raise SceneError(f"{out_path}: output path is a directory")
    lock.acquire()
    ckpt = Checkpoint(checkpoint_dir(out_path), plan.identity())
    ckpt.check_place()
    ckpt.clear_temporaries()
    exists = Path(out_path).exists()
    existing = read_status(out_path) if exists else None
    same = existing is not None and same_identity(existing.get("identity"), plan.identity())
    finished = same and existing is not None and existing.get("stop_reason") != "signal"
    if resume:
        ours, extending = False, False
        if ckpt.exists():
            try:
                differ = ckpt.differences()
                if differ and extension_refused(differ) is not None:
                    raise SceneError(mismatch_message(f"{ckpt.directory}: checkpoint", differ, resume_command))
                ours, extending = True, bool(differ)
            except SceneError as exc:
                if not force:
                    text = str(exc)
                    raise SceneError(text if "--force" in text else f"{text}; pass --force to discard it") from None
        if finished and not extending:
            damaged = verify_digest(out_path)
            if damaged:
                raise SceneError(f"{out_path}: the finished output of this scene is damaged ({damaged}); not calling "
                                 "it complete: run again with --force to replace it")
            if ours and not ckpt.is_finished():
                ckpt.finish()  # killed after the output was complete: the chains' states are kept to extend it
            return "complete"
        if exists and not same and not force:
            own_output = ours and extending and existing is not None and \
                existing.get("identity") == identity_text(ckpt.stored_identity())
            if not (own_output or (ours and ckpt.may_replace(file_fingerprint(out_path)))):
                raise SceneError(_foreign_output(out_path, existing, plan, ckpt, resume_command))
        if ours:
            check_writable(out_path, force=True)
            if extending:
                ckpt.extend(replacing=file_fingerprint(out_path))
                return "extend"
            return "resume"
        if ckpt.has_chains() and not force and not ckpt.exists():
            # Chain files without their run's record: whose they are cannot be told, so they are not discarded.
            raise SceneError(f"{ckpt.directory}: holds chain checkpoints but no readable meta.json (the record of "
                             "the run they belong to); not resuming or discarding them (pass --force to discard "
                             "them, or restore meta.json)")
    elif ckpt.has_chains() and not ckpt.is_finished() and not force:
        raise SceneError(f"{ckpt.directory}: a checkpoint of an unfinished run exists; "
                         "pass --resume to continue it or --force to start over")
    check_writable(out_path, force=force or (resume and same))
    return "fresh"


def same_identity(stored, identity: dict) -> bool:
    """Whether a run file's stored identity text is ``identity``, numbers compared as numbers.

    Files written before the scene's numbers were canonical hold ``10``
    where a scene now says ``10.0``; they are the same scene.
    """
    import json
    if stored == identity_text(identity):
        return True
    try:
        return json.loads(stored) == identity
    except (TypeError, ValueError, RecursionError):
        return False


def _foreign_output(out_path, existing, plan, ckpt, resume_command) -> str:
    """Why ``--resume`` does not write over an existing output, with its differences where it is a run file."""
    if existing is None:
        return (f"{out_path}: output exists and is not an mpiforce run file; not resuming over it "
                "(pass --force to replace it)")
    scene = _output_scene(existing)
    new = plan.identity()["scene"]
    differ = {k: (scene.get(k), new.get(k)) for k in sorted(set(scene) | set(new)) if scene.get(k) != new.get(k)} \
        if scene is not None else {}
    if not differ:
        return (f"{out_path}: output exists and belongs to another scene; not resuming over it "
                "(pass --force to replace it)")
    if extension_refused(differ) is None and not ckpt.exists():
        return (f"{out_path}: output is a run with " + ", ".join(f"{k} = {_value(o)}" for k, (o, _) in differ.items())
                + "; it cannot be extended to " + ", ".join(f"{k} = {_value(n)}" for k, (_, n) in differ.items())
                + f": the chains' checkpoint {ckpt.directory.name} is gone (deleted, or written by a version that "
                  "removed it); pass --force to discard the output and start over")
    return mismatch_message(f"{out_path}: output exists and", differ, resume_command, verb="keep it",
                            extendable=ckpt.exists())


def create_checkpoint(plan) -> None:
    """Rank 0, for a fresh run once its ensembles are built: a new checkpoint, which may replace this output only."""
    out_path = plan.output.path
    Checkpoint(checkpoint_dir(out_path), plan.identity()).create(replacing=file_fingerprint(out_path))
