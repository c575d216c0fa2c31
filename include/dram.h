/*
 * dram.h - C ABI of the dram streaming pose forecaster (DRAM, Ahuja et al.,
 * ICMI 2019): per frame, forecast an avatar's next upper-body pose from its
 * own audio and pose history and from the local interlocutor's audio and pose.
 *
 * Link with the static library (libdram_capi.a / dram_capi.lib) or the shared
 * one (libdram_capi.so / dram_capi.dll / libdram_capi.dylib), built by
 * `cargo build -p dram-capi --release`. Hand-written; `cargo test -p dram-capi`
 * checks every declaration against the Rust source (crates/dram-capi/src).
 *
 * Conventions (every function):
 *
 *  - Status. Every call returns a DramStatus (DRAM_STATUS_OK is 0), except
 *    dram_abi_version and dram_last_error_length, which cannot fail. A failed
 *    call changes nothing: no session moves and no output is written, except
 *    that out-handles are set to NULL and a too-small string buffer receives
 *    a truncated prefix (see Strings).
 *
 *  - Last error. A failure's message (UTF-8, naming the function and the
 *    argument) becomes the calling thread's last error; a success clears it.
 *    dram_abi_version, dram_last_error_length, dram_last_error and
 *    dram_status_name leave it as it is.
 *
 *  - Memory. Nothing allocated by the library reaches the caller except the
 *    two opaque handles, each freed by its _free function (NULL is a no-op).
 *    Buffers are the caller's; the library keeps no pointer to them after a
 *    call returns.
 *
 *  - Buffers. Every array comes with its length in elements (floats, or
 *    bytes). A length must equal what the model needs (a, p, or count x a,
 *    count x p for the batch), else DRAM_STATUS_BAD_LENGTH. A pointer may be
 *    NULL only where its length is 0 and that is what is needed (or where it
 *    is documented as optional: NULL with length 0 means "absent"). Arrays of
 *    floats must be 4-byte aligned; an output must not overlap an input or
 *    another output (DRAM_STATUS_INVALID_ARGUMENT). Inputs must be finite
 *    (else DRAM_STATUS_NON_FINITE). All values are raw (as recorded, not
 *    normalised); the model normalises internally.
 *
 *  - Strings out are copied into (buf, buf_size), buf_size counting the
 *    terminating NUL. If length is not NULL it receives the full length in
 *    bytes (without the NUL). buf_size 0 is a length query: buf is not
 *    touched (may be NULL), length must not be NULL, and the call succeeds.
 *    Otherwise buf must not be NULL and length must not point into it; the
 *    longest prefix that fits in buf_size - 1 bytes (ending on a UTF-8
 *    character boundary) is written with a NUL after it, and
 *    DRAM_STATUS_BUFFER_TOO_SMALL is returned if that was not all of it.
 *
 *  - Handles. A DramModel is immutable: share it between threads freely. A
 *    DramSession is one avatar's state: one thread at a time (different
 *    sessions may step on different threads at once). A session belongs to
 *    the model handle it was created from; every call that takes both
 *    checks this (DRAM_STATUS_WRONG_MODEL, also after the model was freed).
 *    Handles carry a type tag, so passing a session where a model is
 *    expected (or a freed handle, in most cases) is DRAM_STATUS_INVALID_HANDLE;
 *    this check is best-effort, not a licence to pass freed handles.
 *
 *  - Panics inside the library are caught and returned as
 *    DRAM_STATUS_PANIC (a bug: please report the message). This needs the
 *    library built with panic=unwind, the default.
 *
 *  - Streams. Per frame there are four streams: avatar audio (a features),
 *    avatar pose (p = 4 J values: J joints, quaternion w, x, y, z each),
 *    human audio (a) and human pose (p). A step takes the latest frame's
 *    streams and returns the forecast of the avatar's pose one frame later;
 *    one step per frame at dram_model_fps frames per second.
 */
#ifndef DRAM_H
#define DRAM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The ABI version of this header; compare with dram_abi_version() at start-up. */
#define DRAM_ABI_VERSION 1

/* What a call did. Values are stable: never renumbered, new ones appended. */
typedef enum DramStatus {
    DRAM_STATUS_OK = 0,
    /* A required pointer was NULL. */
    DRAM_STATUS_NULL_POINTER = 1,
    /* A buffer length does not match the model's dimensions (or a count overflows). */
    DRAM_STATUS_BAD_LENGTH = 2,
    /* An input value is NaN or infinite. */
    DRAM_STATUS_NON_FINITE = 3,
    /* The session was created from another model handle (or its model was freed). */
    DRAM_STATUS_WRONG_MODEL = 4,
    /* The bytes are not a valid dram model file. */
    DRAM_STATUS_BAD_MODEL_FILE = 5,
    /* The model file could not be read. */
    DRAM_STATUS_IO = 6,
    /* A panic inside the library was caught (a bug). */
    DRAM_STATUS_PANIC = 7,
    /* A string did not fit the buffer: a truncated, NUL-terminated prefix was written. */
    DRAM_STATUS_BUFFER_TOO_SMALL = 8,
    /* Not a live handle of the expected type (best-effort check). */
    DRAM_STATUS_INVALID_HANDLE = 9,
    /* Another invalid argument: index out of range, misaligned or overlapping
       buffers, a session twice in one batch, a kind without the requested output. */
    DRAM_STATUS_INVALID_ARGUMENT = 10,
    /* A panic interrupted a step of this session: reset it before stepping again. */
    DRAM_STATUS_POISONED = 11
} DramStatus;

/* An immutable loaded model. */
typedef struct DramModel DramModel;
/* The streaming state of one avatar. */
typedef struct DramSession DramSession;

/* ---- Version, errors, diagnostics ------------------------------------- */

/* The ABI version of the loaded library. */
uint32_t dram_abi_version(void);

/* Length in bytes of this thread's last error, without the NUL (0 after a success). */
size_t dram_last_error_length(void);

/* Copies this thread's last error into buf (string rules). */
DramStatus dram_last_error(char *buf, size_t buf_size, size_t *length);

/* Copies the enumerator name of a status, e.g. "DRAM_STATUS_NULL_POINTER";
   DRAM_STATUS_INVALID_ARGUMENT if status is no DramStatus value. */
DramStatus dram_status_name(int32_t status, char *buf, size_t buf_size, size_t *length);

/* The SIMD tier the kernels use on this CPU: "avx512vnni", "avx512", "avx2",
   "portable" or "scalar". The environment variable DRAM_SIMD forces one
   (a tier this CPU lacks falls back to the best one below it); it is read
   once per process, by the first model load or call of this function. */
DramStatus dram_simd_tier(char *buf, size_t buf_size, size_t *length);

/* ---- Models ----------------------------------------------------------- */

/* Loads a model file (safetensors) from a NUL-terminated path (bytes on Unix,
   UTF-8 elsewhere). *out receives the handle, or NULL on failure
   (DRAM_STATUS_IO: unreadable; DRAM_STATUS_BAD_MODEL_FILE: not a dram model). */
DramStatus dram_model_load(const char *path, DramModel **out);

/* Loads a model file from len bytes at data (not kept after the call). */
DramStatus dram_model_load_from_memory(const uint8_t *data, size_t len, DramModel **out);

/* Weight precisions of dram_model_with_weight_precision. */
#define DRAM_WEIGHTS_F32 0
#define DRAM_WEIGHTS_F16 1
#define DRAM_WEIGHTS_INT8 2

/* A new handle for the same model whose single steps read its weights at
   precision: DRAM_WEIGHTS_F32 (the trained weights; every loaded model's),
   DRAM_WEIGHTS_F16 (half the bytes; forecasts move by ~0.05% of their range)
   or DRAM_WEIGHTS_INT8 (a quarter of the bytes, integer dot products; ~1.5%).
   Batched steps stay f32 at F16; at INT8 they run batched int8 products
   and equal the single int8 steps bit for bit. *out receives the handle
   (free it with dram_model_free), or NULL; another precision is
   DRAM_STATUS_INVALID_ARGUMENT. Sessions belong to the handle they were
   created from. */
DramStatus dram_model_with_weight_precision(const DramModel *model, uint32_t precision, DramModel **out);

/* The precision single steps of this handle read its weights at. */
DramStatus dram_model_weight_precision(const DramModel *model, uint32_t *precision);

/* Frees a model; NULL is a no-op. No other call may be using it, on any
   thread. Its sessions may still be freed afterwards. */
DramStatus dram_model_free(DramModel *model);

/* Audio features a (per person), pose values p = 4 J, joints J. */
DramStatus dram_model_dims(const DramModel *model, size_t *audio_dim, size_t *pose_dim, size_t *joint_count);

/* Frames per second of the training data: step once per frame at this rate. */
DramStatus dram_model_fps(const DramModel *model, double *fps);

/* The kind: "dram", "dram_no_attention", "early_fusion", "avatar_monadic",
   "avatar_audio", "human_monadic" or "human_audio" (string rules). */
DramStatus dram_model_kind(const DramModel *model, char *buf, size_t buf_size, size_t *length);

/* The temporal network: "tcn" or "lstm" (string rules). */
DramStatus dram_model_variant(const DramModel *model, char *buf, size_t buf_size, size_t *length);

/* The name of joint index (0 <= index < J, pose order: pose values
   4 index .. 4 index + 3 are its quaternion w, x, y, z) (string rules). */
DramStatus dram_model_joint_name(const DramModel *model, size_t index, char *buf, size_t buf_size,
                                 size_t *length);

/* ---- Sessions --------------------------------------------------------- */

/* A new session of model, its previous pose the mean avatar pose of the training data. */
DramStatus dram_session_new(const DramModel *model, DramSession **out);

/* An independent copy of a session (same model, same state): a snapshot
   (DRAM_STATUS_POISONED for a poisoned session). */
DramStatus dram_session_clone(const DramSession *session, DramSession **out);

/* Frees a session; NULL is a no-op. */
DramStatus dram_session_free(DramSession *session);

/* Back to the start of a sequence (frame count 0, past frames forgotten), the
   previous pose set to pose[p] or, if pose is NULL with pose_len 0, to the mean
   pose. Also clears DRAM_STATUS_POISONED. */
DramStatus dram_session_reset(const DramModel *model, DramSession *session, const float *pose, size_t pose_len);

/* One free-running step: the latest frame's avatar audio [a], human audio [a]
   and human pose [p] in, the forecast avatar pose of the next frame out
   (pose_out [p]); the avatar's previous pose is the previous forecast. */
DramStatus dram_session_step(const DramModel *model, DramSession *session, const float *avatar_audio,
                             size_t avatar_audio_len, const float *human_audio, size_t human_audio_len,
                             const float *human_pose, size_t human_pose_len, float *pose_out,
                             size_t pose_out_len);

/* One step with the avatar's observed pose of the latest frame (avatar_pose [p])
   instead of the previous forecast: seeding with recorded frames. */
DramStatus dram_session_step_observed(const DramModel *model, DramSession *session, const float *avatar_audio,
                                      size_t avatar_audio_len, const float *avatar_pose, size_t avatar_pose_len,
                                      const float *human_audio, size_t human_audio_len, const float *human_pose,
                                      size_t human_pose_len, float *pose_out, size_t pose_out_len);

/* count sessions of one model advance one frame; row i of every matrix
   (row-major) belongs to sessions[i]:
     avatar_audio [count, a], human_audio [count, a], human_pose [count, p]: inputs;
     avatar_pose [count, p]: optional (NULL, 0: every session runs free);
     observed [count]: optional (NULL, 0: every row of avatar_pose is used);
       observed[i] != 0 seeds session i with row i of avatar_pose, 0 runs it
       free (that row is not read); needs avatar_pose;
     pose_out [count, p]: the forecasts.
   One matrix-matrix product per layer for all the sessions, on the calling
   thread (its scratch is kept per thread; once it has seen the largest count
   a call allocates nothing). Results equal count single steps up to the
   summation order of the products (about 1e-6 relative) with f32 weights,
   bit for bit with int8 weights; at f16 the batched products read the f32
   weights. A session may appear once; all must belong to model; count 0 is a
   no-op. Everything is checked before any session moves; a panic inside the
   step poisons every session of the call. */
DramStatus dram_session_step_batch(const DramModel *model, DramSession *const *sessions, size_t count,
                                   const float *avatar_audio, size_t avatar_audio_len, const float *avatar_pose,
                                   size_t avatar_pose_len, const uint8_t *observed, size_t observed_len,
                                   const float *human_audio, size_t human_audio_len, const float *human_pose,
                                   size_t human_pose_len, float *pose_out, size_t pose_out_len);

/* The number of steps since the session was created or reset. */
DramStatus dram_session_frames(const DramSession *session, uint64_t *frames);

/* DRAM's residual vector delta = tanh|zd - zm| of the last step (delta_out [p],
   each in [0, 1): 0 follows the monadic forecast, near 1 the dyadic one; zeros
   before the first step). Kind "dram" only, else DRAM_STATUS_INVALID_ARGUMENT. */
DramStatus dram_session_delta(const DramModel *model, const DramSession *session, float *delta_out,
                              size_t delta_out_len);

/* Drawing between model frames (a model at 30 fps, a host drawing at 60-144
   Hz): pose_out [p] = the per-joint slerp of from [p] and to [p] at phase
   (clamped to [0, 1]), each quaternion unit length along the shorter arc (a
   zero quaternion reads as the identity). With from the previous step's
   forecast and to the latest, phase = (now - time of the latest step's
   inputs) * fps: the latest forecast is of a frame still to come, so this
   adds no latency. pose_out must not overlap from or to; allocates nothing. */
DramStatus dram_pose_interpolate(const DramModel *model, const float *from, size_t from_len, const float *to,
                                 size_t to_len, float phase, float *pose_out, size_t pose_out_len);

#ifdef __cplusplus
}
#endif

#endif /* DRAM_H */
