/*
 * stream.c - the dram C ABI end to end, checked against the Rust forecaster.
 *
 *   stream MODEL.safetensors FIXTURE
 *
 * Loads the model twice (from the path, and from memory), creates sessions,
 * and steps them through the fixture's frames: session 0 with the
 * single-session calls (seeded, free-running, reset to a pose midway), the
 * others together with one batched call per frame (each seeded for its own
 * number of frames). Partway through, session 0 is fed every kind of bad
 * input; each must be rejected with its own status and leave the session
 * as it was. Finally every forecast pose and residual vector is compared with
 * the Rust forecaster's (written by `write_fixture`, see its doc for the
 * format and protocol); exits 1 on any failure or a difference beyond
 * 1e-6 relative (+ 1e-7 absolute). Last, a second handle with int8 weights
 * (dram_model_with_weight_precision) steps session 0's inputs again, checked
 * against the Rust forecaster with int8 weights.
 *
 * Build (from the workspace root, after `cargo build -p dram-capi --release`):
 *   cc -std=c11 -Wall -Wextra -Werror -I include crates/dram-capi/examples/c/stream.c \
 *      target/release/libdram_capi.a -lpthread -ldl -lm -o stream
 * or see crates/dram-capi/run-c-example.sh.
 */
#include "dram.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define RTOL 1e-6
#define ATOL 1e-7

static int failures = 0;

/* Prints a failed call's status name and the thread's last error. */
static void report(const char *what, DramStatus st) {
    char name[64], msg[1024];
    dram_status_name((int32_t)st, name, sizeof name, NULL);
    dram_last_error(msg, sizeof msg, NULL);
    fprintf(stderr, "FAIL %s: %s: %s\n", what, name, msg);
}

/* Aborts the run if a call that must succeed fails. */
#define CHECK(call)                                                                                  \
    do {                                                                                             \
        DramStatus st_ = (call);                                                                     \
        if (st_ != DRAM_STATUS_OK) {                                                                 \
            report(#call, st_);                                                                      \
            exit(1);                                                                                 \
        }                                                                                            \
    } while (0)

/* A call that must fail with `want`: prints the message it gave. */
static void expect_status(const char *what, DramStatus got, DramStatus want) {
    char got_name[64], want_name[64], msg[512];
    size_t len = 0;
    dram_status_name((int32_t)got, got_name, sizeof got_name, NULL);
    dram_status_name((int32_t)want, want_name, sizeof want_name, NULL);
    dram_last_error(msg, sizeof msg, &len);
    if (got != want) {
        fprintf(stderr, "FAIL %s: got %s, expected %s (%s)\n", what, got_name, want_name, msg);
        failures++;
    } else if (len == 0) {
        fprintf(stderr, "FAIL %s: %s without a message\n", what, got_name);
        failures++;
    } else {
        printf("  %-28s %-30s %s%s\n", what, got_name, msg, len >= sizeof msg ? "..." : "");
    }
}

/* ---- The fixture ------------------------------------------------------- */

typedef struct {
    uint32_t a, p, sessions, frames, reset_session, reset_frame;
    uint32_t *seed_frames;
    char kind[32], variant[32];
    uint32_t joint_count;
    char (*joints)[64];
    float *avatar_audio, *avatar_pose, *human_audio, *human_pose, *pose, *delta;
    float *pose8; /* session 0 with int8 weights */
} Fixture;

typedef struct {
    const unsigned char *p, *end;
} Cursor;

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        perror(path);
        exit(1);
    }
    size_t cap = 1 << 20, n = 0, got;
    unsigned char *buf = malloc(cap);
    while (buf && (got = fread(buf + n, 1, cap - n, f)) > 0) {
        n += got;
        if (n == cap) {
            cap *= 2;
            buf = realloc(buf, cap);
        }
    }
    if (!buf || ferror(f)) {
        fprintf(stderr, "%s: read error\n", path);
        exit(1);
    }
    fclose(f);
    *len = n;
    return buf;
}

static void need(Cursor *c, size_t n) {
    if ((size_t)(c->end - c->p) < n) {
        fprintf(stderr, "fixture: truncated\n");
        exit(1);
    }
}

static uint32_t get_u32(Cursor *c) {
    need(c, 4);
    uint32_t v = (uint32_t)c->p[0] | (uint32_t)c->p[1] << 8 | (uint32_t)c->p[2] << 16 | (uint32_t)c->p[3] << 24;
    c->p += 4;
    return v;
}

static void get_str(Cursor *c, char *out, size_t size) {
    uint32_t n = get_u32(c);
    need(c, n);
    if (n >= size) {
        fprintf(stderr, "fixture: string too long\n");
        exit(1);
    }
    memcpy(out, c->p, n);
    out[n] = 0;
    c->p += n;
}

static float *get_f32s(Cursor *c, size_t n) {
    need(c, 4 * n);
    float *v = malloc(n * sizeof *v);
    if (!v) exit(1);
    for (size_t i = 0; i < n; i++) {
        uint32_t bits = get_u32(c);
        memcpy(&v[i], &bits, 4);
    }
    return v;
}

static Fixture read_fixture(const char *path) {
    size_t len;
    unsigned char *bytes = read_file(path, &len);
    Cursor c = {bytes, bytes + len};
    need(&c, 8);
    if (memcmp(c.p, "DRAMFIX1", 8) != 0) {
        fprintf(stderr, "%s: not a fixture\n", path);
        exit(1);
    }
    c.p += 8;
    Fixture f;
    f.a = get_u32(&c);
    f.p = get_u32(&c);
    f.sessions = get_u32(&c);
    f.frames = get_u32(&c);
    f.reset_session = get_u32(&c);
    f.reset_frame = get_u32(&c);
    f.seed_frames = malloc(f.sessions * sizeof *f.seed_frames);
    for (uint32_t s = 0; s < f.sessions; s++) f.seed_frames[s] = get_u32(&c);
    get_str(&c, f.kind, sizeof f.kind);
    get_str(&c, f.variant, sizeof f.variant);
    f.joint_count = get_u32(&c);
    f.joints = malloc(f.joint_count * sizeof *f.joints);
    for (uint32_t j = 0; j < f.joint_count; j++) get_str(&c, f.joints[j], sizeof f.joints[j]);
    size_t rows = (size_t)f.sessions * f.frames;
    f.avatar_audio = get_f32s(&c, rows * f.a);
    f.avatar_pose = get_f32s(&c, rows * f.p);
    f.human_audio = get_f32s(&c, rows * f.a);
    f.human_pose = get_f32s(&c, rows * f.p);
    f.pose = get_f32s(&c, rows * f.p);
    f.delta = get_f32s(&c, rows * f.p);
    f.pose8 = get_f32s(&c, (size_t)f.frames * f.p);
    if (c.p != c.end || f.sessions < 2) {
        fprintf(stderr, "%s: unexpected layout\n", path);
        exit(1);
    }
    free(bytes);
    return f;
}

/* Row t of session s of a [sessions][frames][dim] array. */
static const float *row(const Fixture *f, const float *v, uint32_t dim, uint32_t s, uint32_t t) {
    return v + ((size_t)s * f->frames + t) * dim;
}

static double now_seconds(void) {
    struct timespec ts;
    timespec_get(&ts, TIME_UTC);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- Bad input: each call must fail with its own status, changing nothing. */

static void bad_input(const Fixture *f, const DramModel *model, const DramModel *other, DramSession *s,
                      DramSession *batched, uint32_t t) {
    const float *aa = row(f, f->avatar_audio, f->a, 0, t), *ha = row(f, f->human_audio, f->a, 0, t);
    const float *hp = row(f, f->human_pose, f->p, 0, t);
    float out[256], nan_audio[256];
    uint64_t before = 0, after = 0;
    CHECK(dram_session_frames(s, &before));
    printf("bad input (each must be rejected with its own status; session 0 at frame %u):\n", t);

    expect_status("NULL human_pose", dram_session_step(model, s, aa, f->a, ha, f->a, NULL, f->p, out, f->p),
                  DRAM_STATUS_NULL_POINTER);
    expect_status("pose_out too short", dram_session_step(model, s, aa, f->a, ha, f->a, hp, f->p, out, f->p - 1),
                  DRAM_STATUS_BAD_LENGTH);
    memcpy(nan_audio, ha, f->a * sizeof *ha);
    nan_audio[3] = NAN;
    expect_status("NaN in human_audio",
                  dram_session_step(model, s, aa, f->a, nan_audio, f->a, hp, f->p, out, f->p),
                  DRAM_STATUS_NON_FINITE);
    expect_status("session of another model", dram_session_step(other, s, aa, f->a, ha, f->a, hp, f->p, out, f->p),
                  DRAM_STATUS_WRONG_MODEL);
    expect_status("interpolation into itself", dram_pose_interpolate(model, out, f->p, hp, f->p, 0.5f, out, f->p),
                  DRAM_STATUS_INVALID_ARGUMENT);
    expect_status("interpolation at a NaN phase", dram_pose_interpolate(model, hp, f->p, hp, f->p, NAN, out, f->p),
                  DRAM_STATUS_NON_FINITE);
    expect_status("session passed as model",
                  dram_session_step((const DramModel *)(const void *)s, s, aa, f->a, ha, f->a, hp, f->p, out, f->p),
                  DRAM_STATUS_INVALID_HANDLE);
    DramSession *twice[2] = {batched, batched};
    float in_a[512], in_p[512], out2[512];
    for (int i = 0; i < 2; i++) {
        memcpy(in_a + i * f->a, aa, f->a * sizeof *aa);
        memcpy(in_p + i * f->p, hp, f->p * sizeof *hp);
    }
    expect_status("a session twice in a batch",
                  dram_session_step_batch(other, twice, 2, in_a, 2 * f->a, NULL, 0, NULL, 0, in_a, 2 * f->a, in_p,
                                          2 * f->p, out2, 2 * f->p),
                  DRAM_STATUS_INVALID_ARGUMENT);
    static const char junk[] = "certainly not a safetensors file";
    DramModel *m = (DramModel *)(uintptr_t)1; /* a failed call sets it to NULL */
    expect_status("not a model file", dram_model_load_from_memory((const uint8_t *)junk, sizeof junk, &m),
                  DRAM_STATUS_BAD_MODEL_FILE);
    if (m != NULL) {
        fprintf(stderr, "FAIL a failed load left *out non-NULL\n");
        failures++;
    }
    expect_status("missing model file", dram_model_load("/nonexistent/dram/model.safetensors", &m), DRAM_STATUS_IO);
    char small[3];
    size_t len = 0;
    expect_status("kind into a 3-byte buffer", dram_model_kind(model, small, sizeof small, &len),
                  DRAM_STATUS_BUFFER_TOO_SMALL);
    if (strcmp(small, "dr") != 0 || len != strlen(f->kind)) {
        fprintf(stderr, "FAIL truncation: got \"%s\" and length %zu\n", small, len);
        failures++;
    }
    expect_status("joint index out of range", dram_model_joint_name(model, f->joint_count, small, sizeof small, NULL),
                  DRAM_STATUS_INVALID_ARGUMENT);
    if (dram_model_free(NULL) != DRAM_STATUS_OK || dram_session_free(NULL) != DRAM_STATUS_OK) {
        fprintf(stderr, "FAIL freeing NULL is not a no-op\n");
        failures++;
    }
    CHECK(dram_session_frames(s, &after));
    if (after != before) {
        fprintf(stderr, "FAIL a rejected call moved the session (%llu -> %llu frames)\n", (unsigned long long)before,
                (unsigned long long)after);
        failures++;
    }
}

/* ---- Drawing between model frames: dram_pose_interpolate. */

/* |dot| of quaternion q with the normalised r. */
static double abs_dot_unit(const float *q, const float *r) {
    double n = sqrt((double)r[0] * r[0] + (double)r[1] * r[1] + (double)r[2] * r[2] + (double)r[3] * r[3]);
    double d = 0;
    for (int i = 0; i < 4; i++) d += (double)q[i] * r[i];
    return fabs(d) / n;
}

/* Between each pair of consecutive forecasts of session 0: unit quaternions,
   the endpoints at phases 0 and 1, and at 0.5 the same angle to both. */
static void check_interpolation(const DramModel *model, const float *pose, uint32_t frames, size_t p) {
    float out[256];
    size_t checked = 0;
    double worst = 0;
    for (uint32_t t = 1; t < frames; t++) {
        const float *from = pose + (size_t)(t - 1) * p, *to = pose + (size_t)t * p;
        const float phases[3] = {0.0f, 0.5f, 1.0f};
        for (int k = 0; k < 3; k++) {
            CHECK(dram_pose_interpolate(model, from, p, to, p, phases[k], out, p));
            for (size_t j = 0; j < p; j += 4) {
                double n = 0;
                for (int i = 0; i < 4; i++) n += (double)out[j + i] * out[j + i];
                double e = fabs(n - 1.0);
                if (k == 0) e += 1.0 - abs_dot_unit(out + j, from + j);
                if (k == 2) e += 1.0 - abs_dot_unit(out + j, to + j);
                if (k == 1) e += fabs(abs_dot_unit(out + j, from + j) - abs_dot_unit(out + j, to + j));
                if (e > worst) worst = e;
                checked++;
            }
        }
    }
    if (!(worst <= 1e-5)) {
        fprintf(stderr, "FAIL dram_pose_interpolate is off by %.3g\n", worst);
        failures++;
    }
    printf("interpolate: %zu quaternions between consecutive forecasts, worst error %.3g\n", checked, worst);
}

/* ---- Main ------------------------------------------------------------- */

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s MODEL.safetensors FIXTURE\n", argv[0]);
        return 2;
    }
    if (dram_abi_version() != DRAM_ABI_VERSION) {
        fprintf(stderr, "FAIL library ABI %u, header ABI %d\n", dram_abi_version(), DRAM_ABI_VERSION);
        return 1;
    }
    Fixture f = read_fixture(argv[2]);

    /* The same file through both loaders. */
    DramModel *model = NULL, *from_memory = NULL;
    CHECK(dram_model_load(argv[1], &model));
    size_t file_len;
    unsigned char *file = read_file(argv[1], &file_len);
    CHECK(dram_model_load_from_memory(file, file_len, &from_memory));
    free(file); /* the model keeps no pointer into it */

    size_t a, p, joints;
    double fps;
    char kind[32], variant[32], tier[32], joint[64];
    CHECK(dram_model_dims(model, &a, &p, &joints));
    CHECK(dram_model_fps(model, &fps));
    CHECK(dram_model_kind(model, kind, sizeof kind, NULL));
    CHECK(dram_model_variant(model, variant, sizeof variant, NULL));
    CHECK(dram_simd_tier(tier, sizeof tier, NULL));
    if (a != f.a || p != f.p || joints != f.joint_count || strcmp(kind, f.kind) || strcmp(variant, f.variant)) {
        fprintf(stderr, "FAIL model %s %s a %zu p %zu J %zu, fixture %s %s a %u p %u J %u\n", kind, variant, a, p,
                joints, f.kind, f.variant, f.a, f.p, f.joint_count);
        return 1;
    }
    printf("dram C ABI %u, SIMD tier %s\n", dram_abi_version(), tier);
    printf("model %s: kind %s, variant %s, a %zu, p %zu, %.0f fps, joints", argv[1], kind, variant, a, p, fps);
    for (size_t j = 0; j < joints; j++) {
        size_t len = 0;
        CHECK(dram_model_joint_name(model, j, NULL, 0, &len)); /* a length query */
        CHECK(dram_model_joint_name(model, j, joint, sizeof joint, NULL));
        if (len != strlen(joint) || strcmp(joint, f.joints[j]) != 0) {
            fprintf(stderr, "FAIL joint %zu is \"%s\" (length %zu), expected \"%s\"\n", j, joint, len, f.joints[j]);
            failures++;
        }
        printf("%s%s", j ? ", " : " ", joint);
    }
    printf("\n");

    /* Session 0 of the file-loaded model (single-session calls); the rest
       of the memory-loaded one (batched). */
    uint32_t n = f.sessions, nb = n - 1;
    DramSession **sessions = malloc(n * sizeof *sessions);
    CHECK(dram_session_new(model, &sessions[0]));
    for (uint32_t s = 1; s < n; s++) CHECK(dram_session_new(from_memory, &sessions[s]));
    float *aa = malloc((size_t)nb * a * sizeof(float)), *ha = malloc((size_t)nb * a * sizeof(float));
    float *ap = malloc((size_t)nb * p * sizeof(float)), *hp = malloc((size_t)nb * p * sizeof(float));
    float *out = malloc((size_t)nb * p * sizeof(float));
    uint8_t *observed = malloc(nb);
    size_t values = (size_t)n * f.frames * p;
    float *pose = malloc(values * sizeof(float)), *delta = malloc(values * sizeof(float));
    double single_time = 0, batch_time = 0;

    for (uint32_t t = 0; t < f.frames; t++) {
        if (t == f.frames / 3) bad_input(&f, model, from_memory, sessions[0], sessions[1], t);
        /* Session 0, alone. */
        float *pose0 = pose + (size_t)t * p;
        int reset = f.reset_session == 0 && t == f.reset_frame;
        double t0 = now_seconds();
        if (reset) CHECK(dram_session_reset(model, sessions[0], row(&f, f.avatar_pose, f.p, 0, t), p));
        if (t < f.seed_frames[0] && !reset)
            CHECK(dram_session_step_observed(model, sessions[0], row(&f, f.avatar_audio, f.a, 0, t), a,
                                             row(&f, f.avatar_pose, f.p, 0, t), p, row(&f, f.human_audio, f.a, 0, t),
                                             a, row(&f, f.human_pose, f.p, 0, t), p, pose0, p));
        else
            CHECK(dram_session_step(model, sessions[0], row(&f, f.avatar_audio, f.a, 0, t), a,
                                    row(&f, f.human_audio, f.a, 0, t), a, row(&f, f.human_pose, f.p, 0, t), p, pose0,
                                    p));
        single_time += now_seconds() - t0;
        CHECK(dram_session_delta(model, sessions[0], delta + (size_t)t * p, p));

        /* Sessions 1.., one batched call: row i is session i + 1. */
        for (uint32_t i = 0; i < nb; i++) {
            uint32_t s = i + 1;
            if (f.reset_session == s && t == f.reset_frame)
                CHECK(dram_session_reset(from_memory, sessions[s], row(&f, f.avatar_pose, f.p, s, t), p));
            memcpy(aa + i * a, row(&f, f.avatar_audio, f.a, s, t), a * sizeof(float));
            memcpy(ap + i * p, row(&f, f.avatar_pose, f.p, s, t), p * sizeof(float));
            memcpy(ha + i * a, row(&f, f.human_audio, f.a, s, t), a * sizeof(float));
            memcpy(hp + i * p, row(&f, f.human_pose, f.p, s, t), p * sizeof(float));
            observed[i] = t < f.seed_frames[s] && !(f.reset_session == s && t == f.reset_frame);
        }
        t0 = now_seconds();
        CHECK(dram_session_step_batch(from_memory, sessions + 1, nb, aa, nb * a, ap, nb * p, observed, nb, ha, nb * a,
                                      hp, nb * p, out, nb * p));
        batch_time += now_seconds() - t0;
        for (uint32_t i = 0; i < nb; i++) {
            size_t at = ((size_t)(i + 1) * f.frames + t) * p;
            memcpy(pose + at, out + i * p, p * sizeof(float));
            CHECK(dram_session_delta(from_memory, sessions[i + 1], delta + at, p));
        }
    }

    /* Compare with the Rust forecaster. */
    size_t bad = 0, exact = 0;
    double max_abs = 0, max_rel = 0;
    for (int which = 0; which < 2; which++) {
        const float *got = which ? delta : pose, *want = which ? f.delta : f.pose;
        for (size_t i = 0; i < values; i++) {
            double d = fabs((double)got[i] - (double)want[i]), r = fabs((double)want[i]);
            if (got[i] == want[i]) exact++;
            if (d > max_abs) max_abs = d;
            if (r > 0 && d / r > max_rel) max_rel = d / r;
            if (!(d <= ATOL + RTOL * r)) {
                if (bad++ < 5)
                    fprintf(stderr, "FAIL %s session %zu frame %zu value %zu: C %.9g, Rust %.9g\n",
                            which ? "delta" : "pose", i / ((size_t)f.frames * p), i / p % f.frames, i % p,
                            (double)got[i], (double)want[i]);
            }
        }
    }
    check_interpolation(model, pose, f.frames, p);
    uint64_t frames0 = 0;
    CHECK(dram_session_frames(sessions[0], &frames0));
    if (frames0 != f.frames - f.reset_frame) {
        fprintf(stderr, "FAIL session 0 reports %llu frames since its reset, expected %u\n",
                (unsigned long long)frames0, f.frames - f.reset_frame);
        failures++;
    }
    /* Session 0 reads its own copy of the weights, which the batch (of the
       other copy) evicts from the cache every frame: its steps run cold. */
    printf("run: %u sessions x %u frames; session 0 alone %.1f us/step (cold cache), %u batched %.1f us/step\n",
           n, f.frames, 1e6 * single_time / f.frames, nb, 1e6 * batch_time / ((double)f.frames * nb));
    printf("check: %zu pose and residual values vs the Rust forecaster: %zu bit-identical, max abs diff %.3g, "
           "max rel diff %.3g, %zu beyond %.0e relative\n",
           2 * values, exact, max_abs, max_rel, bad, RTOL);

    /* Session 0's inputs again on a handle with int8 weights. */
    DramModel *m8 = NULL;
    DramSession *s8 = NULL;
    uint32_t precision = 99;
    CHECK(dram_model_with_weight_precision(model, DRAM_WEIGHTS_INT8, &m8));
    CHECK(dram_model_weight_precision(m8, &precision));
    if (precision != DRAM_WEIGHTS_INT8) {
        fprintf(stderr, "FAIL the int8 handle reports precision %u\n", precision);
        failures++;
    }
    CHECK(dram_session_new(m8, &s8));
    /* The same session through the batched call (one row): batched int8
       steps equal the single int8 steps bit for bit. */
    DramSession *s8b = NULL;
    CHECK(dram_session_new(m8, &s8b));
    size_t bad8 = 0, batch_diff8 = 0;
    double max8 = 0, max_vs_f32 = 0;
    float *out8 = malloc(p * sizeof(float));
    float *out8b = malloc(p * sizeof(float));
    for (uint32_t t = 0; t < f.frames; t++) {
        int reset = f.reset_session == 0 && t == f.reset_frame;
        if (reset) CHECK(dram_session_reset(m8, s8, row(&f, f.avatar_pose, f.p, 0, t), p));
        if (reset) CHECK(dram_session_reset(m8, s8b, row(&f, f.avatar_pose, f.p, 0, t), p));
        uint8_t obs8 = t < f.seed_frames[0] && !reset;
        CHECK(dram_session_step_batch(m8, &s8b, 1, row(&f, f.avatar_audio, f.a, 0, t), a,
                                      row(&f, f.avatar_pose, f.p, 0, t), p, &obs8, 1, row(&f, f.human_audio, f.a, 0, t),
                                      a, row(&f, f.human_pose, f.p, 0, t), p, out8b, p));
        if (t < f.seed_frames[0] && !reset)
            CHECK(dram_session_step_observed(m8, s8, row(&f, f.avatar_audio, f.a, 0, t), a,
                                             row(&f, f.avatar_pose, f.p, 0, t), p, row(&f, f.human_audio, f.a, 0, t),
                                             a, row(&f, f.human_pose, f.p, 0, t), p, out8, p));
        else
            CHECK(dram_session_step(m8, s8, row(&f, f.avatar_audio, f.a, 0, t), a, row(&f, f.human_audio, f.a, 0, t),
                                    a, row(&f, f.human_pose, f.p, 0, t), p, out8, p));
        for (size_t i = 0; i < p; i++) {
            if (memcmp(&out8[i], &out8b[i], sizeof(float)) != 0 && batch_diff8++ < 5)
                fprintf(stderr, "FAIL int8 batched frame %u value %zu: %.9g, single step %.9g\n", t, i,
                        (double)out8b[i], (double)out8[i]);
            double want = f.pose8[(size_t)t * p + i], d = fabs((double)out8[i] - want);
            double e32 = fabs((double)out8[i] - (double)f.pose[(size_t)t * p + i]);
            if (d > max8) max8 = d;
            if (e32 > max_vs_f32) max_vs_f32 = e32;
            if (!(d <= ATOL + RTOL * fabs(want)) && bad8++ < 5)
                fprintf(stderr, "FAIL int8 frame %u value %zu: C %.9g, Rust %.9g\n", t, i, (double)out8[i], want);
        }
    }
    printf("int8: %u frames vs the Rust int8 forecaster: max abs diff %.3g, %zu beyond %.0e relative; "
           "max abs diff from the f32 forecast %.3g; batched int8 steps: %zu values differ from the single ones\n",
           f.frames, max8, bad8, RTOL, max_vs_f32, batch_diff8);
    bad += bad8 + batch_diff8;
    free(out8);
    free(out8b);
    CHECK(dram_session_free(s8));
    CHECK(dram_session_free(s8b));
    CHECK(dram_model_free(m8));

    for (uint32_t s = 0; s < n; s++) CHECK(dram_session_free(sessions[s]));
    CHECK(dram_model_free(model));
    CHECK(dram_model_free(from_memory));
    free(sessions), free(aa), free(ha), free(ap), free(hp), free(out), free(observed), free(pose), free(delta);
    if (bad || failures) {
        fprintf(stderr, "FAILED: %zu mismatches, %d other failures\n", bad, failures);
        return 1;
    }
    printf("OK\n");
    return 0;
}
