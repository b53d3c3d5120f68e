"""Indices of the numba kernels' vectors and their compile options: ``P`` (float64 parameters)
and ``FL`` (int64 flags), filled by ``NumbaEngine._parameters`` (``csrc/contact_rows.c`` repeats
the ``P_*`` and ``F_*`` indices as enums); the integer state ``IS`` and the grid vectors ``GI``,
``GF`` of the step loop; the status codes of :func:`~dem_drum.dem.nb_kernels.driver.run_steps`."""

# indices into P
(P_KN, P_KT, P_GN, P_GT, P_GNW, P_GTW, P_MU, P_MUW, P_ZETA, P_ZETAW, P_ES, P_GS,
 P_R, P_DELTA, P_RC, P_L, P_RHOP, P_RHOF, P_ETA, P_G, P_CM, P_HALFSKIN2, P_TOL, P_SKIN) = range(24)
N_P = 24
# indices into FL
(F_PERIODIC, F_HERTZ, F_DRAG, F_BRENNER, F_GRAV, F_CB, F_SN, F_AM, F_PRED, F_WALLSPRING,
 F_PAIRS, F_DEBUG, F_CROWS, F_UF, F_JD, F_CLAMP, F_BR, F_BTAB) = range(18)
N_FL = 18

# status codes of run_steps
OK, NEED_GROW, LEFT_TUBE = 0, 1, 2

_JIT = dict(cache=True, fastmath=False, error_model="numpy", boundscheck=False)
#: the step kernels: LLVM may use reciprocals and ignore the sign of zero, but neither fuse
#: multiply-adds nor reassociate (those make the rounding depend on how a kernel is inlined,
#: and the compiled step loop would then differ from the profiled one); NaN/inf semantics are
#: kept so that a blow-up still shows as non-finite
_FAST = dict(_JIT, fastmath={"arcp", "nsz", "afn"})

NCHUNK_MAX = 64
# integer state vector IS
(S_FLAG, S_REBUILDS, S_SORTS, S_STEP, S_NCHUNK, S_SORT_EVERY, S_BAD, S_NEED) = range(8)
N_IS = 8
# grid vectors GI (int) and GF (float)
(G_NX, G_NY, G_NZ, G_NZS) = range(4)
(G_HX, G_HZ, G_X0) = range(3)
