/* The adapter's end of the HIL link (fmus/hil/protocol.py DeviceLink in C): one connected UDP socket to
 * the device, POSIX or Winsock. hil_link_exchange is the only call that waits, never longer
 * than receive_timeout. No allocation. */
#ifndef HIL_LINK_H
#define HIL_LINK_H

#include "hil_protocol.h"

#ifdef _WIN32
typedef uintptr_t hil_socket_t; /* SOCKET */
#else
typedef int hil_socket_t;
#endif

typedef struct {
    hil_socket_t sock;
    int is_open;
    char host[64];
    int port;
    double receive_timeout, retry_interval; /* [s]; retry_interval <= 0: never */
    uint32_t session, seq, last_accepted;   /* seq: last sequence number sent */
    unsigned long refused;                  /* ICMP port unreachable seen */
    double last_rtt;                        /* [s], NaN before the first exchange */
    HilCounters counters;
    unsigned char key[HIL_MAX_KEY_BYTES];   /* version 2's pre-shared key; key_len 0: version 1 */
    size_t key_len;
} HilLink;

/* Open, bind (loopback for a loopback device, else any) and connect. session 0: random.
 * 0, or -1 with the system's reason in msg. */
int hil_link_open(HilLink *link, const char *address, int port, int local_port, double receive_timeout,
                  double retry_interval, uint32_t session, char *msg, size_t msg_size);

/* Speak version 2 under key[0..key_len) from now on (after hil_link_open); key_len 0: version 1.
 * 0, or -1 if the key is longer than HIL_MAX_KEY_BYTES. */
int hil_link_set_key(HilLink *link, const unsigned char *key, size_t key_len);

/* The pre-shared key in the file path, as fmus/hil/protocol.py load_key reads it: its bytes (the
 * first 4096), surrounding ASCII white space removed, at least HIL_MIN_KEY_BYTES, and (POSIX) the
 * file not readable by group or others. 0, or -1 with the reason in msg (the reference's words). */
int hil_load_key(const char *path, unsigned char key[HIL_MAX_KEY_BYTES], size_t *key_len, char *msg, size_t msg_size);

/* Send one command (the next sequence number); returns that number. */
uint32_t hil_link_send(HilLink *link, double t, double u1, double u2, uint32_t flags);

/* Send the step's command and wait for the state answering it (retries after retry_interval).
 * 0 and *state, or -1 (link lost) with the reason in msg, at receive_timeout at the latest or at
 * once on "port unreachable" if refused_is_lost. */
int hil_link_exchange(HilLink *link, double t, double u1, double u2, uint32_t flags, int refused_is_lost,
                      HilState *state, char *msg, size_t msg_size);

/* Best effort, no wait: FINAL (zero force, session closed). */
void hil_link_send_final(HilLink *link, double t, uint32_t flags);

void hil_link_close(HilLink *link);

/* Seconds of a monotonic clock. */
double hil_monotonic(void);

/* "accepted=.. rejected=.. retries=.. rejected_truncated=.. ..." for logs. */
void hil_counters_text(const HilCounters *c, char *out, size_t size);

#endif
