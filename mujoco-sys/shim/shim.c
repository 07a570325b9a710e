/* olx error shim: turns MuJoCo's fatal mju_error into a status code, and collects warnings.
 *
 * How it works (the scheme of MuJoCo 2.2.2's own Python bindings): before each guarded call
 * the thread-local error hook `_mjPRIVATE__set_tls_error_fn` points at `tls_error_handler`,
 * and `setjmp` marks this thread's jump buffer. If MuJoCo calls mju_error, the handler copies
 * the message and `longjmp`s straight back into the guarded wrapper, skipping MuJoCo's frames
 * (allowed by MuJoCo's documentation: error callbacks must not return *to MuJoCo*). Only C
 * frames (the wrapper and MuJoCo's C engine) lie between setjmp and longjmp.
 *
 * Warnings go through the process-wide `mju_user_warning` into a per-thread list that the
 * Rust wrapper drains after each call; MuJoCo's own default would append to MUJOCO_LOG.TXT in
 * the current directory. The process-wide `mju_user_error` is only a last resort for errors
 * raised outside guarded calls: it prints the message and aborts (MuJoCo would otherwise wait
 * for Enter and exit(1), after writing MUJOCO_LOG.TXT).
 */
#include "shim.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static _Thread_local jmp_buf tls_jump;
static _Thread_local char tls_error_msg[OLX_SHIM_MSG_LEN];

static _Thread_local char tls_warnings[OLX_SHIM_MAX_WARNINGS][OLX_SHIM_WARNING_LEN];
static _Thread_local int tls_warning_count = 0;
static _Thread_local int tls_warning_dropped = 0;

/* Copies at most dst_len - 1 bytes of src and always terminates dst (when dst_len > 0). */
static void copy_message(char* dst, int dst_len, const char* src) {
  if (dst == NULL || dst_len <= 0) {
    return;
  }
  if (src == NULL) {
    dst[0] = '\0';
    return;
  }
  size_t n = strlen(src);
  if (n > (size_t)(dst_len - 1)) {
    n = (size_t)(dst_len - 1);
  }
  memcpy(dst, src, n);
  dst[n] = '\0';
}

static void tls_error_handler(const char* msg) {
  copy_message(tls_error_msg, OLX_SHIM_MSG_LEN, msg);
  longjmp(tls_jump, 1);
}

static void collect_warning(const char* msg) {
  if (tls_warning_count < OLX_SHIM_MAX_WARNINGS) {
    copy_message(tls_warnings[tls_warning_count], OLX_SHIM_WARNING_LEN, msg);
    tls_warning_count++;
  } else {
    tls_warning_dropped++;
  }
}

static void fatal_error_handler(const char* msg) {
  fprintf(stderr,
          "olx: MuJoCo error outside a guarded call (this is a bug in olx or in code calling "
          "mujoco-sys directly): %s\n",
          msg != NULL ? msg : "(no message)");
  fflush(stderr);
  abort();
}

void olx_shim_install_handlers(void) {
  mju_user_warning = collect_warning;
  mju_user_error = fatal_error_handler;
}

int olx_shim_warning_count(void) { return tls_warning_count; }

const char* olx_shim_warning(int i) {
  if (i < 0 || i >= tls_warning_count) {
    return NULL;
  }
  return tls_warnings[i];
}

int olx_shim_dropped_warnings(void) { return tls_warning_dropped; }

void olx_shim_clear_warnings(void) {
  tls_warning_count = 0;
  tls_warning_dropped = 0;
}

void* olx_shim_guard_begin(void) {
  tls_error_msg[0] = '\0';
  _mjPRIVATE__set_tls_error_fn(tls_error_handler);
  return &tls_jump;
}

int olx_shim_guard_end(int failed, char* msg, int msg_len) {
  _mjPRIVATE__set_tls_error_fn(NULL);
  int status = OLX_SHIM_OK;
  if (failed) {
    copy_message(msg, msg_len, tls_error_msg);
    status |= OLX_SHIM_ERROR;
  }
  if (tls_warning_count > 0 || tls_warning_dropped > 0) {
    status |= OLX_SHIM_WARNED;
  }
  return status;
}

int olx_shim_step(const mjModel* m, mjData* d, char* msg, int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_step(m, d));
}

int olx_shim_step1(const mjModel* m, mjData* d, char* msg, int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_step1(m, d));
}

int olx_shim_step2(const mjModel* m, mjData* d, char* msg, int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_step2(m, d));
}

int olx_shim_forward(const mjModel* m, mjData* d, char* msg, int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_forward(m, d));
}

int olx_shim_reset_data(const mjModel* m, mjData* d, char* msg, int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_resetData(m, d));
}

int olx_shim_reset_data_keyframe(const mjModel* m, mjData* d, int key, char* msg, int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_resetDataKeyframe(m, d, key));
}

int olx_shim_make_data(const mjModel* m, mjData** out, char* msg, int msg_len) {
  *out = NULL;
  OLX_SHIM_GUARDED(msg, msg_len, *out = mj_makeData(m));
}

int olx_shim_copy_data(mjData* dest, const mjModel* m, const mjData* src, char* msg,
                       int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_copyData(dest, m, src));
}

int olx_shim_load_model(const char* filename, const mjVFS* vfs, mjModel** out, char* msg,
                        int msg_len) {
  *out = NULL;
  OLX_SHIM_GUARDED(msg, msg_len, *out = mj_loadModel(filename, vfs));
}

int olx_shim_contact_force(const mjModel* m, const mjData* d, int id, mjtNum* result, char* msg,
                           int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mj_contactForce(m, d, id, result));
}
