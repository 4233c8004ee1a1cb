"""Closed-loop screening on val seeds: one line per finished episode in OUT (resumable).

    python cl.py OUT CELLS METHODS FIRST_SEED COUNT      (from the repository root, 2 worker processes)

As run (2026-12-21; paths made relative and the prototype prior replaced by the library class afterwards):
    C=pick_place/seen,pick_place/unseen_position,stack_bowls/unseen_position
    python cl.py cl1.jsonl $C dg_w1,base,dg,consensus 50700 20
    python cl.py cl2.jsonl $C toward_0.5,bon_oracle,bon_prm 50700 20
    python cl.py cl3.jsonl $C toward_0.25 50700 20
    python cl.py cl4.jsonl $C towardt_0.5,towardr_0.5 50700 20              (a second session, the same day)
    python cl.py cl5.jsonl $C dgrot_30,dgrot_100 50700 20
    python cl.py cl6.jsonl $C estt,estt:../prm_rover_dagger/runs/R1/final 50700 20
    python cl.py cl7.jsonl $C noisyt_0.5 50700 20
    python cl.py cl8.jsonl $C dgrotx_30 50700 20
    R=../prm_rover_dagger/runs; P=../prm_grounded/runs     (absolute paths as run; made relative in the file)
    python cl.py cl9.jsonl $C ens:shipped+$R/R1/final+$R/R2/final+$P/P1/final+$P/P2/final 50700 20
    python cl.py cl10.jsonl $C noisyt_0.5_0.5,noisyt_0.5_0.9 50700 20
    python cl.py cl11.jsonl $C fieldt_0.5_0.02 50700 20
    python cl.py cl12.jsonl $C dgcarry 50700 20
    python cl.py cl13.jsonl $C shrinkt_0.6 50700 20
    python cl.py cl14.jsonl $C shrinkxy_0.25,shrinkt_0.25 50700 20      (a third session, 2026-12-21/22)
    python cl.py cl15.jsonl $C towardxy_0.5,towardz_0.5,estz 50700 20
    python cl.py cl16.jsonl $C towardxy_0.25 50700 20
    python cl.py cl17.jsonl $C progxy_expert_2,progxy_m_2,progxy_prm_2 50700 20    (2026-12-23)
    python cl.py logdir.jsonl $C logdir 50700 10     (its dirs_*.jsonl merged, x, y, z kept, into dirs.jsonl)
    (misloc_S, half.MislocatedExpert, was written for a screen that was not run; LocatedExpert uses it)
    L=../verifier_locator runs (out of git): see its README
    python cl.py cl19.jsonl $C loc:$L/H0_0.5,loc:$L/H0_1.0 50700 20
    python cl.py cl20.jsonl $C loctrue:$L/H0_0.5,locexp:$L/H0 50700 20
    python cl.py cl21.jsonl $C loc:$L/H1_1.0,loctrue:$L/H1_1.0 50700 20
    (cl22-cl32.jsonl are in ../verifier_locator/: its README gives their commands; 2026-12-23)
    (../verifier_picker/ ran method pick:RUN, RUN one of its runs, out of git, with this file: its screen*.jsonl)
A method whose name holds "carry" patches RoVerSelector in its worker process: run it alone in its own call.
A method MODE:FOLDER (dg or random) runs RoVer with the PRM checkpoint FOLDER (../prm_rover_dagger/); bon:FOLDER
that PRM's best of the 8 proposals.
"""
import sys, json, os, itertools
from multiprocessing import Pool
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
OUT = sys.argv[1]
CELLS = sys.argv[2].split(",")
METHODS = sys.argv[3].split(",")
SEEDS = range(int(sys.argv[4]), int(sys.argv[4]) + int(sys.argv[5]))
CK = os.path.abspath("models/checkpoints/dp")

def one(key):
    import torch
    torch.set_num_threads(1)
    from rover_drake.rollout.settings import LoopSettings, make_loop, make_verifier
    from rover_drake.rollout.episode import run_episode
    from rover_drake.verifiers.reference import ConsensusScorer
    from rover_drake.verifiers.consensus_prior import ConsensusPrior
    cell, method, seed = key
    task, cond = cell.split("/")
    common = dict(task=task, condition=cond, policy="dp", policy_checkpoint=CK, privileged=True)
    k32 = lambda mode="random", **kw: LoopSettings(**common, rover=True, N=8, M=24, mode=mode, **kw)  # K = 32
    prm_at = lambda f: {"prm": os.path.abspath(f)} if f and f != "shipped" else {}  # a PRM folder's settings
    if method.startswith("pick:"):  # pick:RUN: ../verifier_picker/'s listwise verifier RUN, random expansion, K = 32
        sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "verifier_picker"))
        from picker import PickerScorer
        s, scorer = k32(), PickerScorer(method[5:])
    elif ":" in method and not method.startswith(("estt", "ens:", "estz", "loc:", "loctrue:", "locnow:", "locexp:")):  # dg:PRM / random:PRM: RoVer with the PRM checkpoint folder PRM; bon:PRM: its best of 8
        mode, folder = method.split(":", 1)
        n_exp, mode = (0, "random") if mode == "bon" else (24, mode)
        s = LoopSettings(**common, rover=True, N=8, M=n_exp, mode=mode, prm_dtype="fp32", prm=os.path.abspath(folder))
        scorer = make_verifier(s)[0]
    elif method == "base":
        s, scorer = LoopSettings(**common, rover=False, N=1, M=0), None
    elif method == "consensus":
        s, scorer = k32(), ConsensusScorer(8)
    elif method.startswith(("estt", "estz")):  # estt / estt:PRM: nearest to (the PRM's estimate in t, m in r), dg,
        from half import EstimateTranslation      # K = 32; estz: the estimate in z only, m elsewhere
        folder = method.split(":", 1)[1] if ":" in method else None
        s = k32("dg", prm_dtype="fp32", **prm_at(folder))
        scorer = EstimateTranslation(make_verifier(s)[0], "z" if method.startswith("estz") else "t")
    elif method.startswith("ens:"):  # ens:A+B+...: RoVer-DG with the ensemble of those PRM checkpoint folders
        from half import Ensemble
        s = k32("dg", prm_dtype="fp32")
        scorer = Ensemble([make_verifier(k32("dg", prm_dtype="fp32", **prm_at(f)))[0] for f in method[4:].split("+")])
    elif method.startswith(("shrinkt_", "shrinkxy_")):  # shrinkt_G: nearest (G x_t, m_r); shrinkxy_G: only x, y
        from half import ShrunkExpertTranslation        # scaled; random expansion, K = 32
        s = k32()
        scorer = ShrunkExpertTranslation(task, float(method.split("_")[1]), "xy" if "xy" in method else "xyz")
    elif method.startswith("fieldt_"):  # fieldt_S_CELL: nearest (x_t + n(tool position), m_r), random expansion
        from half import FieldNoiseTranslation
        s = k32()
        parts = method.split("_")
        scorer = FieldNoiseTranslation(task, float(parts[1]), seed, float(parts[2]))
    elif method.startswith("noisyt_"):  # noisyt_S[_RHO]: nearest (x_t + N(0, S^2), m_r), random expansion, K = 32;
        from half import NoisyExpertTranslation  # RHO: the noise's correlation from one selection to the next
        s = k32()
        parts = method.split("_")
        scorer = NoisyExpertTranslation(task, float(parts[1]), seed, float(parts[2]) if len(parts) > 2 else 0.0)
    elif method.startswith(("loc:", "loctrue:", "locnow:")):  # loc:RUN_F[_gG][_aA][_dg]: ../verifier_locator/'s verifier RUN (a folder), toward its
        sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "verifier_locator"))
        from locator import LocatorScorer, TruePointsScorer, TrueNowScorer  # estimate by F in x, y; random expansion, or
        rest = method.split(":", 1)[1]                         # direction-guided with _dg; loctrue:...: its head
        rest, dg = (rest[:-3], True) if rest.endswith("_dg") else (rest, False)  # on the true points;
        gate, agree = 0.0, None                                 # _gG: gated within G cm; _aA: not where m and
        if rest.rsplit("_", 1)[1].startswith("a"):              # e agree to cosine A (LocatorScorer)
            rest, g = rest.rsplit("_", 1); agree = float(g[1:])
        if rest.rsplit("_", 1)[1].startswith("g"):
            rest, g = rest.rsplit("_", 1); gate = float(g[1:])
        run, f = rest.rsplit("_", 1)
        s = k32("dg" if dg else "random")
        kind = {"loc": LocatorScorer, "loctrue": TruePointsScorer, "locnow": TrueNowScorer}[method.split(":")[0]]
        scorer = kind(os.path.abspath(run), task, float(f), gate, agree)  # locnow: the head on where things are now
    elif method.startswith("locexp:"):  # locexp:RUN: misloc with the offsets of RUN's locator at each tick
        sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "verifier_locator"))
        from locator import mislocation_fn
        from half import LocatedExpert
        s = k32()
        scorer = LocatedExpert(task, mislocation_fn(os.path.abspath(method.split(":", 1)[1])))
    elif method.startswith("misloc_"):  # misloc_S: towardxy_0.5 with the expert's object positions off by
        from half import MislocatedExpert  # N(0, S^2) metres per episode (half.MislocatedExpert)
        s = k32()
        scorer = MislocatedExpert(task, float(method.split("_")[1]), seed)
    elif method.startswith("progxy_"):  # progxy_SRC_LAM: progress along SRC's x, y direction (expert, m or prm),
        from half import ProgressXY     # less LAM |pose - m|^2; random expansion, K = 32
        _, src, lam = method.split("_")
        s = k32(prm_dtype="fp32")
        scorer = ProgressXY(src, lam, task=task, prm=make_verifier(s)[0] if src == "prm" else None)
    elif method.startswith("logdir"):  # logdir: consensus's choice, logging m, e, x per selection (half.DirectionLog)
        from half import DirectionLog   # to OUT's folder, dirs_CELL_SEED.jsonl
        s = k32(prm_dtype="fp32")
        path = os.path.join(os.path.dirname(os.path.abspath(OUT)), f"dirs_{task}_{cond}_{seed}.jsonl")
        scorer = DirectionLog(path, task, make_verifier(s)[0])
    elif method.startswith(("towardt_", "towardr_", "towardxy_", "towardz_")):  # towardD_F: toward the expert in
        from half import TowardExpertIn                                    # the dims D (half.DIMS) only
        s = k32()
        dims, f = method[6:].split("_")
        scorer = TowardExpertIn(task, float(f), dims)
    elif method.startswith("toward"):  # toward_F: nearest to (1-F) m + F expert, random expansion, K = 32
        from half import TowardExpert
        s = k32()
        scorer = TowardExpert(task, float(method.split("_")[1]))
    elif method.startswith("bon"):  # bon_oracle / bon_prm: best of the 8 proposals, no expansion
        from rover_drake.verifiers.reference import OracleScorer
        s = LoopSettings(**common, rover=True, N=8, M=0, mode="random", prm_dtype="fp32")
        scorer = OracleScorer(task) if method == "bon_oracle" else make_verifier(s)[0]
    else:
        mode = "dg" if method.startswith("dg") else "random"
        s = k32(mode, prm_dtype="fp32")
        prm, _ = make_verifier(s)
        w = float(method.split("_w")[1]) if "_w" in method else 0.0
        scorer = ConsensusPrior(prm, w) if w > 0 else prm
        if method.startswith(("dgrot_", "dgrotx_")):  # dgrot_LAM: RoVer-DG, the PRM's reward less LAM |rot(a) -
            from half import RotationTowardExpert     # rot(m)|^2; dgrotx_LAM: toward m_r + 0.5 (x_r - m_r) instead
            f = 0.5 if method.startswith("dgrotx_") else 0.0
            scorer = RotationTowardExpert(prm, task, float(method.split("_")[1]), f)
    if "carry" in method:  # dgcarry...: the chosen refinement also shifts the parent chunk's later steps
        from half import carry_refinement
        carry_refinement()
    loop, _ = make_loop(s, scene_seed=seed, prm=scorer)
    r = run_episode(loop, seed=seed).as_dict()
    return {"cell": cell, "method": method, "seed": seed, "success": bool(r["success"]), "steps": r.get("steps")}

if __name__ == "__main__":
    done = set()
    if os.path.exists(OUT):
        for line in open(OUT):
            d = json.loads(line); done.add((d["cell"], d["method"], d["seed"]))
    todo = [k for k in itertools.product(CELLS, METHODS, SEEDS) if k not in done]
    todo.sort(key=lambda k: (k[2], k[0], k[1]))  # seed-major: every method advances together
    with Pool(2, maxtasksperchild=8) as pool, open(OUT, "a") as f:
        for row in pool.imap_unordered(one, todo):
            f.write(json.dumps(row) + "\n"); f.flush()
