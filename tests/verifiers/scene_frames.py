"""A scene's first observation, as the loop renders it, for the tests of shipped verifiers."""


def first_observation(task: str, condition: str, seed: int, privileged: bool = False):
    """(the loop's observation at the start of scene `seed`, the scene), with the scripted base and no RoVer;
    `privileged` adds `obs["privileged"]` (the scene, for the expert's action)."""
    from rover_drake.rollout.settings import LoopSettings, make_loop

    loop, _ = make_loop(LoopSettings(task=task, condition=condition, policy="scripted", rover=False,
                                     privileged=privileged), scene_seed=seed)
    return loop.diagram.GetOutputPort("observation").Eval(loop.create_context(seed)), loop.scene
