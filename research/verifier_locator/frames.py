"""First observations of many `seen` scenes, labelled with the points the locator learns (training seeds only).

    python frames.py TASK FIRST COUNT OUT.npz      (one process; run two for two cores)

Each row: the overhead frame, the state, the instruction and its two points (the object to grasp, the place it
goes), and a counterfactual: the instruction with the colours of the two candidates swapped, and the points that
then hold (pick_place: the other block and the other square; stack_bowls: the two bowls exchange roles). The pixels
are the same, so only the words can move the estimate.
"""
import sys
import numpy as np


def counterfactual(scene):
    """(instruction, object xy, place xy) for the scene's own words and for the words with colours swapped."""
    named, place = scene.object(scene.target["object"]), scene.object(scene.target["place"])
    own = (scene.instruction, named.position[:2], place.position[:2])
    if scene.task == "stack_bowls":
        text = scene.instruction.replace(named.color, "\0").replace(place.color, named.color).replace("\0", place.color)
        return own, (text, place.position[:2], named.position[:2])
    from rover_drake.tasks.pick_place import PickPlace
    other = next(o for o in scene.objects if o.kind == named.kind and o.name != named.name)
    other_place = next(o for o in scene.objects if o.kind == place.kind and o.name != place.name)
    swaps = ((PickPlace.block_words(named), PickPlace.block_words(other)),
             (f"{place.color} square", f"{other_place.color} square"))
    text = scene.instruction
    for i, (a, _) in enumerate(swaps):
        text = text.replace(a, f"\0{i}\0")
    for i, (_, b) in enumerate(swaps):
        text = text.replace(f"\0{i}\0", b)
    return own, (text, other.position[:2], other_place.position[:2])


def main(task, first, count, out):
    import torch
    torch.set_num_threads(1)
    from rover_drake.rollout.settings import LoopSettings, make_loop
    settings = LoopSettings(task=task, condition="seen", policy="scripted", rover=False, cameras=True)
    rows = {k: [] for k in ("seed", "overhead", "state", "points", "cf_points")}
    text, cf = [], []
    for seed in range(first, first + count):
        loop, _ = make_loop(settings, scene_seed=seed)
        obs = loop.diagram.GetOutputPort("observation").Eval(loop.create_context(seed))
        own, other = counterfactual(loop.scene)
        if own[0] == other[0]:
            raise RuntimeError(f"seed {seed}: the swap left {own[0]!r} unchanged")
        rows["seed"].append(seed)
        rows["overhead"].append(np.asarray(obs["overhead"]))
        rows["state"].append(np.asarray(obs["state"], np.float32))
        rows["points"].append(np.array([own[1], own[2]], np.float32))
        rows["cf_points"].append(np.array([other[1], other[2]], np.float32))
        text.append(own[0]); cf.append(other[0])
    np.savez_compressed(out, **{k: np.stack(v) for k, v in rows.items()}, instruction=np.array(text),
                        counterfactual=np.array(cf), task=task)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
