/* The servo tick loop of the simulated DIJIT in C: the work of dijit_gym.sim.tick_loop's numpy
 * reference (PythonTickLoop), the same arithmetic in the same order, without Python in the loop.
 *
 * Plain C with no MuJoCo headers: the caller passes the addresses of mj_step and mj_kinematics
 * and raw pointers into MjData, so the library needs no build-time MuJoCo and works with the
 * one Python loaded. Loaded with ctypes (it is built as an extension module only so that pip
 * compiles it). Compile without contracting a*b+c into FMA, so results match numpy's bit for bit.
 */
#include <math.h>

typedef void (*mj_fn)(const void *model, void *data);

/* Must match _BankStruct in tick_loop.py field for field. */
typedef struct {
  mj_fn mj_step;
  mj_fn mj_kinematics;
  const void *model;
  void *data;
  int substeps;
  int n;                          /* servos */
  double *pulse;                  /* commanded angle of each servo, as its pulse asks */
  double *pot_error;              /* potentiometer error for the current pulse */
  const double *half_band;        /* half the deadband */
  const double *limit;            /* half band plus a hair: outside it the servo drives */
  double *drive_target;           /* where each servo drives its shaft (state) */
  double *ctrl;                   /* MjData ctrl of the servo actuators */
  const double *shaft;            /* MjData qpos of the servo rotors */
  const double *shaft_vel;        /* MjData qvel of the servo rotors */
  double *output;                 /* servo output after backlash (state) */
  double *play_lo;                /* edges of the play, relative to the shaft (ServoPlay) */
  double *play_hi;
  const double *next_pulse;       /* a command on its way (the right eye's, 33 ms after the */
  const double *next_pot_error;   /* left's): pulse, potentiometer error and play edges from */
  const double *next_play_lo;     /* `switch_at` */
  const double *next_play_hi;
} dijit_servo_bank;

/* Must match _LinkageStruct in tick_loop.py; the numbers of HeadLinkage.kernel_params(). */
typedef struct {
  const double *bars; /* four-bar tables: left pan, left tilt, right pan, right tilt rows */
  int n_grid;
  double span_deg, step_deg;
  double eye_offset[6]; /* horn offsets: left pan, tilt, roll, right pan, tilt, roll */
  double roll_gain[2], pan_from_tilt[2], tilt_from_pan[2];
  double neck_lever_ratio;
  double neck_offset[3]; /* pan, left, right */
  double joint_lo[9], joint_hi[9]; /* mechanical stops, deg */
  int joint_qpos[9], joint_dof[9];
  double *qpos, *qvel; /* MjData */
} dijit_linkage;

static const double DEG_PER_RAD = 180.0 / 3.14159265358979323846;
static const double RAD_PER_DEG = 3.14159265358979323846 / 180.0;

/* Run up to max_ticks ticks; with settle != 0 stop once every rotor has turned slower than
 * tol (rad/s) for still_ticks ticks in a row, counting only from the tick a pending command
 * (switch_at >= 0) reached its servos. Returns the number of ticks run. */
int dijit_run_ticks(const dijit_servo_bank *b, int max_ticks, int settle, int still_ticks, double tol,
                    int switch_at) {
  int still = 0, ticks = 0;
  while (ticks < max_ticks) {
    if (ticks == switch_at) {
      for (int i = 0; i < b->n; i++) {
        b->pulse[i] = b->next_pulse[i];
        b->pot_error[i] = b->next_pot_error[i];
        b->play_lo[i] = b->next_play_lo[i];
        b->play_hi[i] = b->next_play_hi[i];
      }
    }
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
      double lo = b->shaft[i] + b->play_lo[i], hi = b->shaft[i] + b->play_hi[i];
      double out = b->output[i] > lo ? b->output[i] : lo;
      b->output[i] = out < hi ? out : hi;
      if (fabs(b->shaft_vel[i]) > tol) moving = 1;
    }
    if (settle) {
      still = (moving || ticks <= switch_at) ? 0 : still + 1;
      if (still >= still_ticks) break;
    }
  }
  return ticks;
}

static double clamp(double x, double lo, double hi) {
  double y = x > lo ? x : lo;
  return y < hi ? y : hi;
}

/* HeadLinkage._bar: four-bar `row` at input x (deg), interpolated from its table. */
static double bar(const dijit_linkage *L, int row, double x) {
  double pos = (clamp(x, -L->span_deg, L->span_deg - L->step_deg) + L->span_deg) * (1.0 / L->step_deg);
  int i = (int)pos;
  const double *table = L->bars + (long)row * L->n_grid;
  double lo = table[i];
  return lo + (table[i + 1] - lo) * (pos - i);
}

/* The servo outputs through the linkages to the head's joints (qpos, at rest), then the
 * kinematics: HeadLinkage.joints_deg, the stops and SimHead's joint update. */
void dijit_update_joints(const dijit_servo_bank *b, const dijit_linkage *L) {
  double s[9], joint[9];
  for (int i = 0; i < 9; i++) s[i] = b->output[i] * DEG_PER_RAD;
  for (int eye = 0; eye < 2; eye++) {
    int base = 3 * eye;
    double pan = bar(L, 2 * eye, s[base] + L->eye_offset[base]);
    double tilt = bar(L, 2 * eye + 1, s[base + 1] + L->eye_offset[base + 1]);
    joint[base] = pan + L->pan_from_tilt[eye] * tilt;
    joint[base + 1] = tilt + L->tilt_from_pan[eye] * pan;
    joint[base + 2] = L->roll_gain[eye] * (s[base + 2] + L->eye_offset[base + 2]);
  }
  double left = (s[7] + L->neck_offset[1]) * RAD_PER_DEG, right = (s[8] + L->neck_offset[2]) * RAD_PER_DEG;
  double sl = L->neck_lever_ratio * sin(left), sr = L->neck_lever_ratio * sin(right);
  joint[6] = s[6] + L->neck_offset[0];
  joint[7] = asin(clamp((sl + sr) / 2, -1.0, 1.0)) * DEG_PER_RAD;
  joint[8] = asin(clamp((sl - sr) / 2, -1.0, 1.0)) * DEG_PER_RAD;
  for (int i = 0; i < 9; i++) {
    double stopped = joint[i] > L->joint_lo[i] ? joint[i] : L->joint_lo[i];
    stopped = stopped < L->joint_hi[i] ? stopped : L->joint_hi[i];
    L->qpos[L->joint_qpos[i]] = stopped * RAD_PER_DEG;
    L->qvel[L->joint_dof[i]] = 0.0;
  }
  b->mj_kinematics(b->model, b->data);
}
