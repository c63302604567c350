#!/usr/bin/python3
"""Two skeleton generalization reports (bench/pose_generalization.py --json)
of the same cells side by side: mean MPJPE per motion kind and rig, A -> B,
and per rig the median, mean and worst MPJPE, the wrists' median, PCK@100's
median and the clips with a left/right swap (medians over cells, so they
can differ slightly from the report's own per-clip summary lines).

    /usr/bin/python3 bench/pose_compare.py A.json B.json
"""
import json, statistics as st, sys
v=json.load(open(sys.argv[1]));h=json.load(open(sys.argv[2]))
def key(c): return (c['run'], c['rig'])
hv={key(c):c for c in h['cells']}
rigs=['ring8','ring6_hd','ring4','ceiling8']
kinds=[]
for c in v['cells']:
    if c['kind'] not in kinds: kinds.append(c['kind'])
print("| kind | cells/rig | " + " | ".join(rigs) + " | all rigs |")
print("|---|---|" + "---|"*(len(rigs)+1))
for k in kinds:
    row=[]; allv=[]; allh=[]
    n=0
    for r in rigs:
        cs=[c for c in v['cells'] if c['kind']==k and c['rig']==r]
        n=len(cs)
        a=[c['mpjpe_mm'] for c in cs]; b=[hv[key(c)]['mpjpe_mm'] for c in cs]
        if any(x is None for x in a+b): row.append("null"); continue
        allv+=a; allh+=b
        row.append("%.0f → %.0f" % (st.mean(a), st.mean(b)))
    cut = 100*(1-st.mean(allh)/st.mean(allv)) if allv else float('nan')
    print("| %s | %d | %s | %.0f → %.0f (−%.0f %%) |" % (k, n, " | ".join(row), st.mean(allv), st.mean(allh), cut))
for r in rigs:
    cs=[c for c in v['cells'] if c['rig']==r]
    a=[c['mpjpe_mm'] for c in cs]; b=[hv[key(c)]['mpjpe_mm'] for c in cs]
    wa=[c['wrist_mm'] for c in cs]; wb=[hv[key(c)]['wrist_mm'] for c in cs]
    pa=[c['pck100'] for c in cs]; pb=[hv[key(c)]['pck100'] for c in cs]
    sa=sum(1 for c in cs if c['swaps']); sb=sum(1 for c in cs if hv[key(c)]['swaps'])
    print("%s: median %.1f → %.1f, mean %.1f → %.1f, worst %.0f → %.0f, wrists median %.0f → %.0f, PCK median %.2f → %.2f, clips with a swap %d → %d" % (r, st.median(a), st.median(b), st.mean(a), st.mean(b), max(a), max(b), st.median(wa), st.median(wb), st.median(pa), st.median(pb), sa, sb))
