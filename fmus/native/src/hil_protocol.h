/* ThrustTube HIL protocol, versions 1 and 2 (docs/hil.md): the C twin of fmus/hil/protocol.py.
 * Fixed little-endian datagrams: a 16-byte header (magic "TTHL", version, type, length, session,
 * sequence number), a body and, in version 1, a CRC-32 (IEEE 802.3) of all bytes before it; in
 * version 2 instead an HMAC-SHA-256 tag of them, truncated to 16 bytes, under a pre-shared key. */
#ifndef HIL_PROTOCOL_H
#define HIL_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define HIL_VERSION 1
#define HIL_VERSION_AUTH 2
#define HIL_TAG_SIZE 16
#define HIL_MIN_KEY_BYTES 32
#define HIL_MAX_KEY_BYTES 4096
#define HIL_TYPE_COMMAND 1
#define HIL_TYPE_STATE 2
#define HIL_DEFAULT_PORT 50210
/* read for the key file when key_file is empty (fmus/hil/protocol.py KEY_ENV) */
#define HIL_KEY_ENV "ESCMRAC_HIL_KEY_FILE"
#define HIL_HEADER_SIZE 16
#define HIL_COMMAND_SIZE 48
#define HIL_STATE_SIZE 84
#define HIL_COMMAND_SIZE_V2 60
#define HIL_STATE_SIZE_V2 96
#define HIL_MAX_DATAGRAM 96

/* command flags */
#define HIL_FLAG_ENABLE 1u
#define HIL_FLAG_HELLO 2u
#define HIL_FLAG_FAULT 4u
#define HIL_FLAG_FINAL 8u
#define HIL_FLAG_RETRY 16u

/* status bits: 0-7 device, 8-15 adapter */
#define HIL_STATUS_LIMIT_1 1u
#define HIL_STATUS_LIMIT_2 2u
#define HIL_STATUS_FAULT 4u
#define HIL_STATUS_ESTOP 8u
#define HIL_STATUS_WATCHDOG 16u
#define HIL_STATUS_ENABLED 32u
#define HIL_STATUS_DEVICE_CLAMPED 64u
#define HIL_ADAPTER_LINK_LOST 256u
#define HIL_ADAPTER_FORCE_CLAMPED 512u
#define HIL_ADAPTER_POSITION_LIMIT 1024u
#define HIL_ADAPTER_DEVICE_FAULT 2048u
#define HIL_ADAPTER_BAD_INPUT 4096u

/* Rejection reasons, in the order of fmus/hil/protocol.py REASONS; HIL_OK = accepted. */
typedef enum {
    HIL_TRUNCATED, HIL_BAD_MAGIC, HIL_BAD_VERSION, HIL_BAD_LENGTH, HIL_BAD_CHECKSUM, HIL_BAD_TYPE,
    HIL_NON_FINITE, HIL_BAD_MAC, /* malformed ones end here (bad_mac: version 2 only) */
    HIL_SESSION, HIL_DUPLICATE, HIL_OUT_OF_ORDER, HIL_STALE,
    HIL_REASONS,
    HIL_OK = -1
} HilReason;

typedef struct {
    uint32_t session, seq;
    double t, u1, u2;
    uint32_t flags;
} HilCommand;

typedef struct {
    uint32_t session, seq;
    double device_time, x1, v1, x2, v2, f1, f2;
    uint32_t status, rejected;
} HilState;

typedef struct {
    unsigned long accepted, retries, gaps;
    unsigned long rejected[HIL_REASONS];
} HilCounters;

/* The reason's name as in fmus/hil/protocol.py REASONS ("truncated", ...). */
const char *hil_reason_name(int reason);

uint32_t hil_crc32(const unsigned char *data, size_t n);

/* Write the 48 bytes of a command datagram to out. */
void hil_pack_command(const HilCommand *c, unsigned char out[HIL_COMMAND_SIZE]);
/* Write the 84 bytes of a state datagram to out. */
void hil_pack_state(const HilState *s, unsigned char out[HIL_STATE_SIZE]);

/* Validate a datagram in the order of docs/hil.md; HIL_OK and *cmd or *state filled (whichever
 * expected_type says; the other may be NULL), else the rejection reason. */
int hil_parse(const unsigned char *data, size_t n, int expected_type, HilCommand *cmd, HilState *state);

/* The same under a key: key == NULL is version 1 (the functions above), else version 2 with the
 * HMAC-SHA-256 tag under key[0..key_len). Packing returns the datagram's size. */
size_t hil_pack_command_key(const HilCommand *c, const unsigned char *key, size_t key_len,
                            unsigned char out[HIL_MAX_DATAGRAM]);
size_t hil_pack_state_key(const HilState *s, const unsigned char *key, size_t key_len,
                          unsigned char out[HIL_MAX_DATAGRAM]);
int hil_parse_key(const unsigned char *data, size_t n, int expected_type, const unsigned char *key, size_t key_len,
                  HilCommand *cmd, HilState *state);

unsigned long hil_total_rejected(const HilCounters *c);

#endif
