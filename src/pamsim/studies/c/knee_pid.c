/* The paper's knee under its PID, written as plain C: the same model, controller and
 * integration as pamsim's compiled engine (pamsim.plants.knee with a 5/3 valve, the orifice
 * law and Tondu-Lopez muscles; pamsim.controllers.pid; a fixed-step explicit Runge-Kutta
 * method), one thread, for `pamsim bench` to time pamsim against.
 *
 * Build:  cc -O3 -march=native -o knee_pid knee_pid.c -lm
 * Run:    knee_pid INPUT OUTPUT REPEATS
 * INPUT is what pamsim.studies.c_bench writes: little-endian float64 values, a header of
 * counts, the model's constants in the order of PARAMETERS below, the tableau, the PID's
 * gains and state, the start state and the reference rows. OUTPUT receives the angle at
 * every control instant, then the best wall time of one run over REPEATS [s].
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

enum { THETA, OMEGA, P1, P2, AIR1, AIR2, N_STATES = 8 };

/* The model's constants, in the order pamsim.studies.c_bench writes them. */
typedef struct {
    double pulley, shank_mass, shank_length, inertia, payload, external_torque, gravity, eps0;
    double l1, l2, rest_area1, a1, b1, k1, rest_area2, a2, b2, k2;
    double viscous1, coulomb1, width1, viscous2, coulomb2, width2, same_friction;
    double volume_scale1, cos2_1, volume_scale2, cos2_2, tube;
    double gas, temperature, polytropic, p_supply, p_atm, max_area, flow_gain, gamma,
        laminar, r_crit, psi_choked, psi_laminar, pressure_limit;
} Model;

static double tondu_lopez(double p_gauge, double eps, double rest_area, double a, double b,
                          double k) {
    if (p_gauge <= 0.0) return 0.0;
    double shortening = 1.0 - k * eps;
    if (shortening <= 0.0) return 0.0;
    double shape = a * shortening * shortening - b;
    if (shape <= 0.0) return 0.0;
    return rest_area * p_gauge * shape;
}

static double dynamic_force(double f, double friction) {
    if (f <= 0.0) return 0.0;
    double force = f - friction;
    return force > 0.0 ? force : 0.0;
}

static double psi(const Model *m, double r) {
    if (r <= m->r_crit) return m->psi_choked;
    if (r < m->laminar) {
        double root = pow(r, 1.0 / m->gamma);
        return sqrt(m->gamma / (m->gamma - 1.0) * (root * root - r * root));
    }
    if (r >= 1.0) return 0.0;
    return m->psi_laminar * (1.0 - r) / (1.0 - m->laminar);
}

static double orifice(const Model *m, double p_from, double p_to, double area) {
    if (area <= 0.0) return 0.0;
    double up = p_from, down = p_to, direction = 1.0;
    if (p_from < p_to) { up = p_to; down = p_from; direction = -1.0; }
    return direction * area * m->flow_gain * psi(m, down / up) * up;
}

static void rhs(const Model *m, const double *x, double u, double *dx) {
    double travel = m->pulley * x[THETA], d1 = travel / m->l1;
    double d2 = m->l2 == m->l1 ? d1 : travel / m->l2;
    double eps1 = m->eps0 + d1, eps2 = m->eps0 - d2;
    double travel_rate = m->pulley * x[OMEGA], rate1 = travel_rate / m->l1;
    double rate2 = m->l2 == m->l1 ? -rate1 : -travel_rate / m->l2;
    double friction1 = m->viscous1 * rate1 + m->coulomb1 * tanh(rate1 / m->width1);
    double friction2 = m->same_friction != 0.0
                           ? -friction1
                           : m->viscous2 * rate2 + m->coulomb2 * tanh(rate2 / m->width2);
    double f1 = dynamic_force(tondu_lopez(x[P1] - m->p_atm, eps1, m->rest_area1, m->a1, m->b1,
                                          m->k1), friction1);
    double f2 = dynamic_force(tondu_lopez(x[P2] - m->p_atm, eps2, m->rest_area2, m->a2, m->b2,
                                          m->k2), friction2);
    double torque = (f1 - f2) * m->pulley + m->external_torque;
    torque -= (0.5 * m->shank_mass + m->payload) * m->gravity * m->shank_length * sin(x[THETA]);
    double acceleration =
        torque / (m->inertia + m->payload * m->shank_length * m->shank_length);
    /* the 5/3 valve: u > 0 fills the flexor and vents the extensor */
    double c = u > 1.0 ? 1.0 : (u < -1.0 ? -1.0 : u);
    double s1 = c >= 0.0 ? c : 0.0, e1 = c >= 0.0 ? 0.0 : -c, s2 = e1, e2 = s1;
    double a = m->max_area;
    double mdot1 = orifice(m, m->p_supply, x[P1], s1 * a) + orifice(m, m->p_atm, x[P1], e1 * a);
    double mdot2 = orifice(m, m->p_supply, x[P2], s2 * a) + orifice(m, m->p_atm, x[P2], e2 * a);
    double shortened1 = 1.0 - eps1, shortened2 = 1.0 - eps2;
    double v1 = m->volume_scale1 * m->l1 * shortened1 * (1.0 - m->cos2_1 * shortened1 * shortened1)
                + m->tube;
    double v2 = m->volume_scale2 * m->l2 * shortened2 * (1.0 - m->cos2_2 * shortened2 * shortened2)
                + m->tube;
    double vr1 = -m->volume_scale1 * (1.0 - 3.0 * m->cos2_1 * shortened1 * shortened1) * m->l1
                 * rate1;
    double vr2 = -m->volume_scale2 * (1.0 - 3.0 * m->cos2_2 * shortened2 * shortened2) * m->l2
                 * rate2;
    double rt = m->gas * m->temperature;
    dx[THETA] = x[OMEGA];
    dx[OMEGA] = acceleration;
    dx[P1] = m->polytropic * (rt * mdot1 - x[P1] * vr1) / v1;
    dx[P2] = m->polytropic * (rt * mdot2 - x[P2] * vr2) / v2;
    dx[AIR1] = mdot1;
    dx[AIR2] = mdot2;
    dx[6] = 0.0;
    dx[7] = 0.0;
}

static int check_state(const Model *m, const double *x, double margin) {
    for (int i = 0; i < N_STATES; i++)
        if (!isfinite(x[i])) return 1;
    double p_max = m->pressure_limit * (1.0 + margin);
    if (x[P1] <= 0.0 || x[P1] > p_max || x[P2] <= 0.0 || x[P2] > p_max) return 2;
    double d1 = m->pulley * x[THETA] / m->l1;
    double d2 = m->l2 == m->l1 ? d1 : m->pulley * x[THETA] / m->l2;
    if (m->eps0 + d1 < 0.0 || m->eps0 - d2 < 0.0) return 3;
    return 0;
}

/* pamsim.controllers.pid.pid_update: gains [kp, ki, kd, Tf, u_min, u_max, c, Ts], state
 * [integral, filtered derivative, previous derivative input]. */
static double pid(double reference, double measurement, double *state, const double *g) {
    double error = reference - measurement, ts = g[7], tf = g[3];
    double derivative_input = g[6] * reference - measurement;
    state[1] = (tf * state[1] + g[2] * (derivative_input - state[2])) / (tf + ts);
    state[2] = derivative_input;
    double unsaturated = g[0] * error + state[0] + state[1];
    double output = fmin(fmax(unsaturated, g[4]), g[5]);
    int winding_up = (unsaturated > g[5] && error > 0.0) || (unsaturated < g[4] && error < 0.0);
    if (!winding_up) state[0] += g[1] * ts * error;
    return output;
}

static int run(const Model *m, int stages, const double *ta, const double *tb, int n_control,
               int steps, double dt, const double *gains, const double *state0,
               const double *x0, const double *reference, double margin, double *angles) {
    double x[N_STATES], stage[N_STATES], k[8][N_STATES], state[3];
    for (int i = 0; i < N_STATES; i++) x[i] = x0[i];
    for (int i = 0; i < 3; i++) state[i] = state0[i];
    angles[0] = x[THETA];
    for (int i = 0; i < n_control; i++) {
        double u = pid(reference[3 * i], x[THETA], state, gains);
        for (int j = 0; j < steps; j++) {
            for (int s = 0; s < stages; s++) {
                for (int q = 0; q < N_STATES; q++) {
                    double sum = 0.0;
                    for (int r = 0; r < s; r++) sum += ta[s * stages + r] * k[r][q];
                    stage[q] = x[q] + dt * sum;
                }
                rhs(m, s == 0 ? x : stage, u, k[s]);
            }
            for (int q = 0; q < N_STATES; q++) {
                double sum = 0.0;
                for (int s = 0; s < stages; s++) sum += tb[s] * k[s][q];
                x[q] += dt * sum;
            }
            int code = check_state(m, x, margin);
            if (code) return code;
        }
        angles[i + 1] = x[THETA];
    }
    return 0;
}

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(int argc, char **argv) {
    if (argc != 4) { fprintf(stderr, "usage: knee_pid INPUT OUTPUT REPEATS\n"); return 2; }
    FILE *in = fopen(argv[1], "rb");
    if (!in) { perror(argv[1]); return 2; }
    double header[6];  /* n_model, stages, n_control, steps, dt, margin */
    if (fread(header, sizeof(double), 6, in) != 6) { fprintf(stderr, "short input\n"); return 2; }
    int n_model = (int)header[0], stages = (int)header[1], n_control = (int)header[2];
    int steps = (int)header[3];
    double dt = header[4], margin = header[5];
    if (n_model != (int)(sizeof(Model) / sizeof(double)) || stages < 1 || stages > 8) {
        fprintf(stderr, "input does not match this program (%d constants, %d stages)\n",
                n_model, stages);
        return 2;
    }
    Model m;
    double ta[64], tb[8], gains[8], state0[3], x0[N_STATES];
    size_t n_reference = (size_t)3 * (n_control + 1);
    double *reference = malloc(n_reference * sizeof(double));
    double *angles = malloc((n_control + 1) * sizeof(double));
    if (!reference || !angles) return 2;
    if (fread(&m, sizeof(double), n_model, in) != (size_t)n_model
        || fread(ta, sizeof(double), stages * stages, in) != (size_t)(stages * stages)
        || fread(tb, sizeof(double), stages, in) != (size_t)stages
        || fread(gains, sizeof(double), 8, in) != 8 || fread(state0, sizeof(double), 3, in) != 3
        || fread(x0, sizeof(double), N_STATES, in) != N_STATES
        || fread(reference, sizeof(double), n_reference, in) != n_reference) {
        fprintf(stderr, "short input\n");
        return 2;
    }
    fclose(in);
    int repeats = atoi(argv[3]);
    double best = INFINITY;
    int code = 0;
    for (int r = 0; r < (repeats > 0 ? repeats : 1); r++) {
        double started = now();
        code = run(&m, stages, ta, tb, n_control, steps, dt, gains, state0, x0, reference,
                   margin, angles);
        double took = now() - started;
        if (took < best) best = took;
    }
    FILE *out = fopen(argv[2], "wb");
    if (!out) { perror(argv[2]); return 2; }
    fwrite(angles, sizeof(double), n_control + 1, out);
    fwrite(&best, sizeof(double), 1, out);
    fclose(out);
    return code ? 3 : 0;
}
