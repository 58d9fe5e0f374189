/* The servo tick loop of the simulated DIJIT in C: the per-tick work of
 * dijit_gym.sim.tick_loop.run_ticks_python (the reference), without Python in the loop.
 *
 * Plain C with no MuJoCo headers: the caller passes mj_step's address and raw pointers into
 * MjData, so the library needs no build-time MuJoCo and works with the one Python loaded.
 * Loaded with ctypes (it is built as an extension module only so that pip compiles it).
 */
#include <math.h>

typedef void (*mj_step_fn)(const void *model, void *data);

/* Must match ServoBankStruct in tick_loop.py field for field. */
typedef struct {
  mj_step_fn mj_step;
  const void *model;
  void *data;
  int substeps;
  int n;                       /* servos */
  const double *pulse;         /* commanded angle of each servo, as its pulse asks */
  const double *pot_error;     /* potentiometer error for the current pulse */
  const double *half_band;     /* half the deadband */
  const double *limit;         /* half band plus a hair: outside it the servo drives */
  double *drive_target;        /* where each servo drives its shaft (persistent state) */
  double *ctrl;                /* MjData ctrl of the servo actuators */
  const double *shaft;         /* MjData qpos of the servo rotors */
  const double *shaft_vel;     /* MjData qvel of the servo rotors */
  double *output;              /* servo output after backlash (persistent state) */
  const double *backlash;      /* width of the backlash gap */
} dijit_servo_bank;

/* Run up to max_ticks ticks; with settle != 0 stop once every rotor has turned slower than
 * tol (rad/s) for still_ticks ticks in a row. Returns the number of ticks run. */
int dijit_run_ticks(const dijit_servo_bank *b, int max_ticks, int settle, int still_ticks, double tol) {
  int still = 0, ticks = 0;
  while (ticks < max_ticks) {
    for (int i = 0; i < b->n; i++) {
      double err = b->pulse[i] - (b->shaft[i] + b->pot_error[i]);
      if (fabs(err) > b->limit[i]) {
        b->drive_target[i] = b->pulse[i] - b->pot_error[i] - copysign(b->half_band[i], err);
      }
      b->ctrl[i] = b->drive_target[i];
    }
    for (int s = 0; s < b->substeps; s++) b->mj_step(b->model, b->data);
    ticks++;
    int moving = 0;
    for (int i = 0; i < b->n; i++) {
      double half = b->backlash[i] / 2;
      double lo = b->shaft[i] - half, hi = b->shaft[i] + half;
      double out = b->output[i] > lo ? b->output[i] : lo;
      b->output[i] = out < hi ? out : hi;
      if (fabs(b->shaft_vel[i]) > tol) moving = 1;
    }
    if (settle) {
      still = moving ? 0 : still + 1;
      if (still >= still_ticks) break;
    }
  }
  return ticks;
}
