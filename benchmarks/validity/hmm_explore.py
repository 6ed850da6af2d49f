"""Exploration on relief seed 0: lag-L partition and sticky HMM for (lags, K, EM iterations) variants.

Usage: python hmm_explore.py  (prints one line per variant; the K = 430 vs 1000 comparison of REPORT.md)
"""
import sys, time; sys.path[:0]=['/work/research13','/work/research13/snapshot']
import numpy as np, reliefwall, temporal; reliefwall.install()
from smcbench.spec import resolve; from smcbench.dataset import in_memory; from smcbench import metrics
over = eval(sys.argv[1]) if len(sys.argv)>1 else {}
ds=in_memory(resolve("wall",over),0); tr=ds.observations("train"); te=ds.observations("test"); y=ds.truth("test").steps["wall"]
for lags,K,it in [((20,),430,50),(tuple(range(1,21)),430,15),((20,),1000,15),((5,10,20,40),430,30)]:
    t=time.time(); lag=temporal.lag_partition(tr,te,15,0,lags=lags,n_states=K)
    a=metrics.ari(y,lag["labels_test"])
    h=temporal.sticky_hmm(tr,te,15,0,init=lag,n_states=K,n_iter=it)
    print(lags[:4],K,it,"lag",round(a,3),"hmm",round(metrics.ari(y,h["labels_test"]),3),h["stay"],round(time.time()-t),flush=True)
