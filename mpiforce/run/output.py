"""The output's lock and the checks before a run: may it start, resume, or is it done already?"""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from ..store import Checkpoint, check_writable, checkpoint_dir, file_fingerprint, identity_text, read_status
from ..store.files import OutputLock
from ..store.result import verify_digest

__all__ = ["OutputLock", "create_checkpoint", "prepare_output"]


def prepare_output(plan, force: bool, resume: bool, lock: OutputLock) -> str:
    """Rank 0: lock, check the output and the checkpoint.

    ``--resume`` acts only on an output of the same scene: it continues a
    checkpoint of this scene, or finds the output finished, or (the
    checkpoint lost) starts the same scene over from its seeds.  An output
    or checkpoint of another scene is refused unless ``force`` discards it.
    A resumed checkpoint may replace the output its run was started over
    (with ``--force``), and nothing else.

    Returns
    -------
    str
        ``"fresh"`` (the caller creates the new checkpoint once the ensembles
        are built), ``"resume"`` or ``"complete"`` (the output is finished and
        belongs to this scene).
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
    finished = same and existing.get("stop_reason") != "signal"
    if resume:
        ours = False
        if ckpt.exists():
            try:
                ckpt.validate()
                ours = True
            except SceneError as exc:
                if not force:
                    raise SceneError(f"{exc}; pass --force to discard it") from None
        if finished:
            damaged = verify_digest(out_path)
            if damaged:
                raise SceneError(f"{out_path}: the finished output of this scene is damaged ({damaged}); not calling "
                                 "it complete: run again with --force to replace it")
            if ours:
                ckpt.remove()  # killed after the output was complete: nothing left to resume
            return "complete"
        if exists and not same and not force and not (ours and ckpt.may_replace(file_fingerprint(out_path))):
            what = "belongs to another scene" if existing is not None else "is not an mpiforce run file"
            raise SceneError(f"{out_path}: output exists and {what}; not resuming over it "
                             "(pass --force to replace it)")
        if ours:
            check_writable(out_path, force=True)
            return "resume"
        if ckpt.has_chains() and not force and not ckpt.exists():
            # Chain files without their run's record: whose they are cannot be told, so they are not discarded.
            raise SceneError(f"{ckpt.directory}: holds chain checkpoints but no readable meta.json (the record of "
                             "the run they belong to); not resuming or discarding them (pass --force to discard "
                             "them, or restore meta.json)")
    elif ckpt.has_chains() and not force:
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


def create_checkpoint(plan) -> None:
    """Rank 0, for a fresh run once its ensembles are built: a new checkpoint, which may replace this output only."""
    out_path = plan.output.path
    Checkpoint(checkpoint_dir(out_path), plan.identity()).create(replacing=file_fingerprint(out_path))
