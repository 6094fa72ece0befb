/*
 * Hand-written C reference loop for the mav2d speed comparison.
 *
 * Does the full work of one simulation step as SPEC.md describes it:
 *   controller (eq 4-10), classic RK4 with the rotor forces held, divergence check,
 *   footprint clearance against the arena border and EVERY obstacle edge (naive, no
 *   culling), collision / waypoint / time checks, and (single mode) one telemetry row of
 *   13 doubles per step written into a preallocated buffer:
 *     t, x, y, vx, vy, theta, omega, theta_cmd, f1, f2, tau, fc, waypoint(1-based)
 *   The last row holds the final state with NaN commands.
 *
 * Parameters are read at run time from a whitespace-separated file (so the compiler
 * cannot constant-fold the scenario):
 *   m l J g fmin fmax tilt_deg K1 K2 K3x K3y K4x K4y Kgx Kgy Ts max_time radius
 *   xmin ymin xmax ymax  x0 y0
 *   n_wp  (x y) * n_wp
 *   n_obs  { n_vert (x y) * n_vert } * n_obs
 * Initial velocity, pitch and rate are zero; integrator RK4; on collision: stop.
 *
 * Usage:
 *   loop PARAMS single REPS CLEAR      -> REPS seed flights with telemetry, timed
 *   loop PARAMS batch N THREADS CLEAR  -> N vehicles, starts perturbed by U(-0.05, 0.05)
 *                                         (fixed seed), no telemetry, OpenMP over vehicles
 *   CLEAR = 1 computes the clearance every step, 0 skips it (and the collision check).
 *
 * Build: gcc -O2 -march=native -fopenmp loop.c -lm   (no -ffast-math: IEEE maths)
 */
#include <math.h>
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAXWP 64
#define MAXV 1024
#define NCOL 13

enum { RUNNING = 0, REACHED = 1, TIMEOUT = 2, COLLISION = 3, DIVERGED = 4 };
static const char *STATUS_NAME[] = {"running", "reached", "timeout", "collision", "diverged"};

typedef struct {
    double m, l, J, g, fmin, fmax, theta_max, K1, K2, K3[2], K4[2], Kg[2];
    double Ts, max_time, radius;
    double arena[4];
    double start[2];
    int nwp;
    double wp[MAXWP][2];
    int nedge;                 /* all obstacle edges, flattened */
    double ex0[MAXV], ey0[MAXV], ex1[MAXV], ey1[MAXV];
    int nobs;
    int obs_first[MAXWP], obs_n[MAXWP]; /* edge ranges per polygon */
    /* derived */
    double Fx_max, Fy_min, Fy_max;
} Params;

typedef struct {
    int status;
    long steps;
    double min_clear;
    double path_length;
} Result;

static double rd(FILE *f) {
    double v;
    if (fscanf(f, "%lf", &v) != 1) {
        fprintf(stderr, "bad params file\n");
        exit(2);
    }
    return v;
}

static void read_params(const char *path, Params *P) {
    FILE *f = fopen(path, "r");
    if (!f) {
        perror(path);
        exit(2);
    }
    memset(P, 0, sizeof *P);
    P->m = rd(f); P->l = rd(f); P->J = rd(f); P->g = rd(f);
    P->fmin = rd(f); P->fmax = rd(f); P->theta_max = rd(f) * M_PI / 180.0;
    P->K1 = rd(f); P->K2 = rd(f);
    P->K3[0] = rd(f); P->K3[1] = rd(f);
    P->K4[0] = rd(f); P->K4[1] = rd(f);
    P->Kg[0] = rd(f); P->Kg[1] = rd(f);
    P->Ts = rd(f); P->max_time = rd(f); P->radius = rd(f);
    for (int i = 0; i < 4; i++) P->arena[i] = rd(f);
    P->start[0] = rd(f); P->start[1] = rd(f);
    P->nwp = (int)rd(f);
    if (P->nwp < 1 || P->nwp > MAXWP) exit(2);
    for (int i = 0; i < P->nwp; i++) { P->wp[i][0] = rd(f); P->wp[i][1] = rd(f); }
    P->nobs = (int)rd(f);
    if (P->nobs < 0 || P->nobs > MAXWP) exit(2);
    for (int o = 0; o < P->nobs; o++) {
        int nv = (int)rd(f);
        double vx[MAXV], vy[MAXV];
        if (nv < 3 || P->nedge + nv > MAXV) exit(2);
        for (int i = 0; i < nv; i++) { vx[i] = rd(f); vy[i] = rd(f); }
        P->obs_first[o] = P->nedge;
        P->obs_n[o] = nv;
        for (int i = 0; i < nv; i++) {
            int j = (i + 1) % nv;
            P->ex0[P->nedge] = vx[i]; P->ey0[P->nedge] = vy[i];
            P->ex1[P->nedge] = vx[j]; P->ey1[P->nedge] = vy[j];
            P->nedge++;
        }
    }
    fclose(f);
    P->Fx_max = 2.0 * P->fmin * tan(P->theta_max);
    P->Fy_min = 2.0 * P->fmin;
    P->Fy_max = 2.0 * P->fmax;
}

/* NaN-agnostic min/max (the states are finite wherever these are used); libm fmin/fmax
 * are not inlined without -ffast-math and would dominate the geometry cost. */
static inline double mn(double a, double b) { return a < b ? a : b; }
static inline double mx(double a, double b) { return a > b ? a : b; }

static inline double clip(double v, double lo, double hi) {
    return v < lo ? lo : (v > hi ? hi : v);
}

/* ------------------------------------------------------------------ geometry */
static inline double cross3(double ox, double oy, double ax, double ay, double bx, double by) {
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox);
}

/* squared distance from p to segment ab (square roots are taken once per clearance:
 * sqrt is monotone and correctly rounded, so the minimum is unchanged bit for bit) */
static inline double pt_seg2(double px, double py, double ax, double ay, double bx, double by) {
    double dx = bx - ax, dy = by - ay;
    double L2 = dx * dx + dy * dy;
    double t = 0.0;
    if (L2 > 0.0) t = clip(((px - ax) * dx + (py - ay) * dy) / L2, 0.0, 1.0);
    double qx = px - (ax + t * dx), qy = py - (ay + t * dy);
    return qx * qx + qy * qy;
}

static inline int in_box(double px, double py, double ax, double ay, double bx, double by) {
    return mn(ax, bx) <= px && px <= mx(ax, bx) && mn(ay, by) <= py && py <= mx(ay, by);
}

static inline double seg_seg2(double ax, double ay, double bx, double by,
                             double cx, double cy, double dx, double dy) {
    double d1 = cross3(cx, cy, dx, dy, ax, ay);
    double d2 = cross3(cx, cy, dx, dy, bx, by);
    double d3 = cross3(ax, ay, bx, by, cx, cy);
    double d4 = cross3(ax, ay, bx, by, dx, dy);
    if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0)))
        return 0.0;
    if ((d1 == 0.0 && in_box(ax, ay, cx, cy, dx, dy)) || (d2 == 0.0 && in_box(bx, by, cx, cy, dx, dy)) ||
        (d3 == 0.0 && in_box(cx, cy, ax, ay, bx, by)) || (d4 == 0.0 && in_box(dx, dy, ax, ay, bx, by)))
        return 0.0;
    double r = pt_seg2(ax, ay, cx, cy, dx, dy);
    r = mn(r, pt_seg2(bx, by, cx, cy, dx, dy));
    r = mn(r, pt_seg2(cx, cy, ax, ay, bx, by));
    r = mn(r, pt_seg2(dx, dy, ax, ay, bx, by));
    return r;
}

/* even-odd ray casting over one polygon's edges */
static inline int inside(const Params *P, int o, double px, double py) {
    int in = 0;
    int e0 = P->obs_first[o], e1 = e0 + P->obs_n[o];
    for (int e = e0; e < e1; e++) {
        double x1 = P->ex0[e], y1 = P->ey0[e], x2 = P->ex1[e], y2 = P->ey1[e];
        if ((y1 > py) != (y2 > py)) {
            double xi = x1 + (py - y1) * (x2 - x1) / (y2 - y1);
            if (px < xi) in = !in;
        }
    }
    return in;
}

static double clearance(const Params *P, double x, double y, double theta) {
    double c = cos(theta), s = sin(theta), l = P->l;
    double ax = x - l * c, ay = y + l * s, bx = x + l * c, by = y - l * s;
    const double *A = P->arena;
    double r = mn(mn(ax - A[0], A[2] - ax), mn(ay - A[1], A[3] - ay));
    r = mn(r, mn(mn(bx - A[0], A[2] - bx), mn(by - A[1], A[3] - by)));
    r = mx(r, 0.0);
    double r2 = INFINITY; /* squared distance to the nearest obstacle */
    for (int o = 0; o < P->nobs; o++) {
        if (inside(P, o, ax, ay) || inside(P, o, bx, by)) {
            r2 = 0.0;
            continue;
        }
        int e0 = P->obs_first[o], e1 = e0 + P->obs_n[o];
        for (int e = e0; e < e1; e++)
            r2 = mn(r2, seg_seg2(ax, ay, bx, by, P->ex0[e], P->ey0[e], P->ex1[e], P->ey1[e]));
    }
    return mn(r, sqrt(r2));
}

/* ------------------------------------------------------------------ dynamics */
static inline void deriv(const double *s, double a_thrust, double alpha, double g, double *d) {
    d[0] = s[2];
    d[1] = s[3];
    d[2] = a_thrust * sin(s[4]);
    d[3] = a_thrust * cos(s[4]) - g;
    d[4] = s[5];
    d[5] = alpha;
}

static Result fly(const Params *P, double x0, double y0, int do_clear, double *tel) {
    double s[6] = {x0, y0, 0.0, 0.0, 0.0, 0.0};
    const double m = P->m, l = P->l, J = P->J, g = P->g, Ts = P->Ts;
    int active = 0;
    long k = 0;
    int status = RUNNING;
    double minc = do_clear ? clearance(P, s[0], s[1], s[4]) : INFINITY;
    double path = 0.0;
    double *row = tel;
    while (status == RUNNING) {
        /* controller, eq 4-10 */
        const double wx = P->wp[active][0], wy = P->wp[active][1];
        double rcx = s[0] + P->Kg[0] * (wx - s[0]);
        double rcy = s[1] + P->Kg[1] * (wy - s[1]);
        double Fx = m * P->K3[0] * (rcx - s[0]) - m * P->K4[0] * s[2];
        double Fy = m * P->K3[1] * (rcy - s[1]) - m * P->K4[1] * s[3] + m * g;
        Fx = clip(Fx, -P->Fx_max, P->Fx_max);
        Fy = clip(Fy, P->Fy_min, P->Fy_max);
        double theta_cmd = atan(Fx / Fy);
        double fc = sqrt(Fx * Fx + Fy * Fy);
        double tau_max = (fc - 2.0 * P->fmin) * l;
        double tau = clip(J * P->K1 * (theta_cmd - s[4]) - J * P->K2 * s[5], -tau_max, tau_max);
        double f1 = clip(fc / 2.0 + tau / (2.0 * l), P->fmin, P->fmax);
        double f2 = clip(fc / 2.0 - tau / (2.0 * l), P->fmin, P->fmax);
        if (tel) {
            row[0] = k * Ts;
            for (int i = 0; i < 6; i++) row[1 + i] = s[i];
            row[7] = theta_cmd; row[8] = f1; row[9] = f2; row[10] = tau; row[11] = fc;
            row[12] = active + 1;
            row += NCOL;
        }
        /* RK4, whole state at each stage, forces held */
        const double at = (f1 + f2) / m, alpha = (f1 - f2) * l / J, h = Ts;
        double k1[6], k2[6], k3[6], k4[6], tmp[6];
        deriv(s, at, alpha, g, k1);
        for (int i = 0; i < 6; i++) tmp[i] = s[i] + 0.5 * h * k1[i];
        deriv(tmp, at, alpha, g, k2);
        for (int i = 0; i < 6; i++) tmp[i] = s[i] + 0.5 * h * k2[i];
        deriv(tmp, at, alpha, g, k3);
        for (int i = 0; i < 6; i++) tmp[i] = s[i] + h * k3[i];
        deriv(tmp, at, alpha, g, k4);
        double px = s[0], py = s[1];
        for (int i = 0; i < 6; i++) s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        k++;
        double t = k * Ts;
        path += sqrt((s[0] - px) * (s[0] - px) + (s[1] - py) * (s[1] - py));
        /* 1. divergence */
        int bad = 0;
        for (int i = 0; i < 6; i++) bad |= !isfinite(s[i]) || fabs(s[i]) > 1e6;
        if (bad) { status = DIVERGED; break; }
        /* 2. collision */
        if (do_clear) {
            double c = clearance(P, s[0], s[1], s[4]);
            if (c < minc) minc = c;
            if (c <= 0.0) { status = COLLISION; break; }
        }
        /* 3. waypoint */
        double dx = s[0] - P->wp[active][0], dy = s[1] - P->wp[active][1];
        if (sqrt(dx * dx + dy * dy) < P->radius) {
            active++;
            if (active == P->nwp) { status = REACHED; active--; break; }
        }
        /* 4. time */
        if (t >= P->max_time) status = TIMEOUT;
    }
    if (tel) {
        row[0] = k * Ts;
        for (int i = 0; i < 6; i++) row[1 + i] = s[i];
        for (int i = 7; i < 12; i++) row[i] = NAN;
        row[12] = active + 1;
    }
    Result r = {status, k, minc, path};
    return r;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static uint64_t splitmix64(uint64_t *st) {
    uint64_t z = (*st += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double uniform(uint64_t *st) { return (splitmix64(st) >> 11) * 0x1.0p-53; }

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s PARAMS single REPS CLEAR | PARAMS batch N THREADS CLEAR\n",
                argv[0]);
        return 2;
    }
    Params P;
    read_params(argv[1], &P);
    long max_rows = (long)ceil(P.max_time / P.Ts) + 2;

    if (strcmp(argv[2], "single") == 0) {
        int reps = atoi(argv[3]);
        int do_clear = argc > 4 ? atoi(argv[4]) : 1;
        double *tel = malloc(sizeof(double) * NCOL * max_rows);
        double *ns = malloc(sizeof(double) * reps);
        Result r = fly(&P, P.start[0], P.start[1], do_clear, tel); /* warm-up */
        for (int i = 0; i < reps; i++) {
            double t0 = now_s();
            r = fly(&P, P.start[0], P.start[1], do_clear, tel);
            double t1 = now_s();
            ns[i] = (t1 - t0) * 1e9 / r.steps;
        }
        qsort(ns, reps, sizeof(double), cmp_d);
        double maxth = 0.0, fmn = INFINITY, fmx = -INFINITY;
        for (long i = 0; i <= r.steps; i++) {
            maxth = fmax(maxth, fabs(tel[i * NCOL + 5]));
            if (i < r.steps) {
                fmn = fmin(fmn, fmin(tel[i * NCOL + 8], tel[i * NCOL + 9]));
                fmx = fmax(fmx, fmax(tel[i * NCOL + 8], tel[i * NCOL + 9]));
            }
        }
        printf("ns_per_step_median %.3f\n", ns[reps / 2]);
        printf("ns_per_step_min %.3f\n", ns[0]);
        printf("status %s\n", STATUS_NAME[r.status]);
        printf("steps %ld\n", r.steps);
        printf("min_clearance %.10f\n", r.min_clear);
        printf("path_length %.10f\n", r.path_length);
        printf("max_abs_theta_deg %.6f\n", maxth * 180.0 / M_PI);
        printf("force_range %.6f %.6f\n", fmn, fmx);
        printf("final_xy %.12f %.12f\n", tel[r.steps * NCOL + 1], tel[r.steps * NCOL + 2]);
        free(tel);
        free(ns);
        return 0;
    }
    if (strcmp(argv[2], "batch") == 0) {
        long n = atol(argv[3]);
        int threads = argc > 4 ? atoi(argv[4]) : 1;
        int do_clear = argc > 5 ? atoi(argv[5]) : 1;
        double *x0 = malloc(sizeof(double) * n), *y0 = malloc(sizeof(double) * n);
        uint64_t st = 20240601ull;
        for (long i = 0; i < n; i++) {
            x0[i] = P.start[0] + (2.0 * uniform(&st) - 1.0) * 0.05;
            y0[i] = P.start[1] + (2.0 * uniform(&st) - 1.0) * 0.05;
        }
        long total = 0, counts[5] = {0, 0, 0, 0, 0};
        double minc = INFINITY;
        double t0 = omp_get_wtime();
#pragma omp parallel for num_threads(threads) schedule(dynamic, 16) \
    reduction(+ : total) reduction(min : minc)
        for (long i = 0; i < n; i++) {
            Result r = fly(&P, x0[i], y0[i], do_clear, NULL);
            total += r.steps;
            if (r.min_clear < minc) minc = r.min_clear;
#pragma omp atomic
            counts[r.status]++;
        }
        double dt = omp_get_wtime() - t0;
        printf("vehicles %ld\n", n);
        printf("threads %d\n", threads);
        printf("vehicle_steps %ld\n", total);
        printf("seconds %.6f\n", dt);
        printf("vehicle_steps_per_s %.6e\n", total / dt);
        printf("reached %ld timeout %ld collision %ld diverged %ld\n", counts[REACHED],
               counts[TIMEOUT], counts[COLLISION], counts[DIVERGED]);
        printf("min_clearance %.10f\n", minc);
        free(x0);
        free(y0);
        return 0;
    }
    fprintf(stderr, "unknown mode %s\n", argv[2]);
    return 2;
}
