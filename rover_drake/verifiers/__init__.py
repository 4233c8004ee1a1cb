"""Every verifier RoVer can rank candidates with, behind one Protocol (`base.Verifier`): the paper's PRM (`prm/`),
the locator verifier (`locator/`), the reference scorers (`reference`: oracle, consensus) and the consensus prior
(`consensus_prior`). `load_verifier` (`factory`) builds any of them from one spec. Import the submodules directly;
`prm.modeling_prm` and the training modules pull in torch."""

__all__ = ["Verifier", "check_verifier", "load_verifier", "checkpoint_kind"]


def __getattr__(name):  # lazy, so `import rover_drake.verifiers` stays cheap
    if name in ("Verifier", "check_verifier"):
        from . import base
        return getattr(base, name)
    if name in ("load_verifier", "checkpoint_kind"):
        from . import factory
        return getattr(factory, name)
    raise AttributeError(name)
