/* olx error shim: recoverable MuJoCo errors (see shim.c).
 *
 * MuJoCo 2.2.2's mju_error() exits the process unless a handler is installed, and a handler
 * that returns leaves MuJoCo corrupt. The guarded wrappers below install a thread-local error
 * hook, setjmp, call into MuJoCo, and longjmp back from the hook on error, so the caller gets a
 * status code and the message instead of an exit.
 *
 * Status codes returned by every guarded wrapper (bit flags):
 *   OLX_SHIM_OK      (0)  the call completed;
 *   OLX_SHIM_ERROR   (1)  mju_error fired; the message is in `msg` (NUL-terminated, truncated
 *                         to msg_len - 1 bytes) and the mjData must be reset before reuse;
 *   OLX_SHIM_WARNED  (2)  at least one MuJoCo warning is waiting in this thread's warning list
 *                         (olx_shim_warning_count / olx_shim_warning / olx_shim_clear_warnings).
 *
 * Rule: nothing between the setjmp and the longjmp may be a Rust frame, so no Rust mjcb_*
 * callback may be installed while guarded calls run. Guarded calls do not nest.
 */
#ifndef OLX_SHIM_H
#define OLX_SHIM_H
#include <setjmp.h>
#include <mujoco/mujoco.h>

/* Length of the buffer that receives MuJoCo's error message. */
#define OLX_SHIM_MSG_LEN 1024
/* Number of warnings kept per thread until drained; later ones are counted as dropped. */
#define OLX_SHIM_MAX_WARNINGS 16
/* Longest warning text kept (bytes, including the terminating NUL). */
#define OLX_SHIM_WARNING_LEN 512

#define OLX_SHIM_OK 0
#define OLX_SHIM_ERROR 1
#define OLX_SHIM_WARNED 2

/* Exported by libmujoco 2.2.2 but absent from its headers (the Python bindings use them). */
void _mjPRIVATE__set_tls_error_fn(void (*h)(const char*));
void _mjPRIVATE__set_tls_warning_fn(void (*h)(const char*));

/* Installs the process-wide fallbacks mju_user_warning (collects into the calling thread's
 * warning list) and mju_user_error (prints to stderr and aborts; reached only outside guarded
 * calls). Idempotent. With both installed MuJoCo never writes MUJOCO_LOG.TXT. */
void olx_shim_install_handlers(void);

/* Thread-local warning list, filled by MuJoCo warnings raised on this thread. */
int olx_shim_warning_count(void);
/* Warning `i` (0-based, < olx_shim_warning_count()), or NULL when out of range. The pointer is
 * valid until olx_shim_clear_warnings() or the next warning on this thread. */
const char* olx_shim_warning(int i);
/* Warnings that arrived while the list was full, since the last clear. */
int olx_shim_dropped_warnings(void);
void olx_shim_clear_warnings(void);

/* Building blocks of OLX_SHIM_GUARDED (also for render_shim.c): begin installs the TLS error
 * hook and returns this thread's jump buffer; end clears the hook, copies the message on
 * failure and returns the status flags. */
void* olx_shim_guard_begin(void); /* a jmp_buf*, typed void* to keep jmp_buf out of bindings */
int olx_shim_guard_end(int failed, char* msg, int msg_len);

/* Body of a guarded wrapper function: runs `stmt` with mju_error caught and returns the status
 * from the enclosing function. `stmt` must not return or jump out itself. */
#define OLX_SHIM_GUARDED(msg, msg_len, stmt)            \
  do {                                                  \
    if (setjmp(*(jmp_buf*)olx_shim_guard_begin()) == 0) {\
      stmt;                                             \
      return olx_shim_guard_end(0, (msg), (msg_len));   \
    }                                                   \
    return olx_shim_guard_end(1, (msg), (msg_len));     \
  } while (0)

/* Guarded MuJoCo entry points: same arguments as the mj_* function, plus the message buffer. */
int olx_shim_step(const mjModel* m, mjData* d, char* msg, int msg_len);
int olx_shim_step1(const mjModel* m, mjData* d, char* msg, int msg_len);
int olx_shim_step2(const mjModel* m, mjData* d, char* msg, int msg_len);
int olx_shim_forward(const mjModel* m, mjData* d, char* msg, int msg_len);
int olx_shim_reset_data(const mjModel* m, mjData* d, char* msg, int msg_len);
int olx_shim_reset_data_keyframe(const mjModel* m, mjData* d, int key, char* msg, int msg_len);
/* *out receives the new mjData (NULL on error). */
int olx_shim_make_data(const mjModel* m, mjData** out, char* msg, int msg_len);
/* Copies src into dest (same model); dest must come from mj_makeData(m). */
int olx_shim_copy_data(mjData* dest, const mjModel* m, const mjData* src, char* msg, int msg_len);
/* *out receives the model (NULL on failure; MuJoCo reports the reason as a warning). */
int olx_shim_load_model(const char* filename, const mjVFS* vfs, mjModel** out, char* msg,
                        int msg_len);
/* mj_contactForce for contact `id` (caller validates 0 <= id < d->ncon). */
int olx_shim_contact_force(const mjModel* m, const mjData* d, int id, mjtNum* result, char* msg,
                           int msg_len);

#endif
