"""Every verifier RoVer can rank candidates with, behind one Protocol (`base.Verifier`): the paper's PRM (`prm/`),
the locator verifier (`locator/`), the reference scorers (`reference`: oracle, consensus) and the consensus prior
(`consensus_prior`). Import the submodules directly; `prm.modeling_prm` and the training modules pull in torch."""
